"""One training run carried to its end: trained, resumed from its checkpoint, or reused when it finished before.
What ``usvnav reproduce`` and ``usvnav sweep`` do with each of their runs."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

from usvnav.evaluation.evaluate import finish_run
from usvnav.training import checkpoint, runs
from usvnav.training.config import TrainConfig
from usvnav.training.loop import train


class RunConfigDiffers(ValueError):
    """A run directory kept from before (finished, or with a checkpoint to resume from) holds a run of other
    settings than the ones asked for now: ``changes`` names them (``dqn.lr 0.001 -> 0.002``, the run's value
    first)."""

    def __init__(self, message: str, changes: list[str]) -> None:
        super().__init__(message)
        self.changes = changes


def is_finished(run: Path) -> bool:
    """A run that trained to its end and was evaluated (its ``eval.json`` and ``summary.json`` are written last)."""
    return (run / runs.EVAL).is_file() and (run / runs.SUMMARY).is_file()


def has_checkpoint(run: Path) -> bool:
    return (run / checkpoint.FILENAME).is_file()


def check_run_config(cfg: TrainConfig, run: Path, what: str | None = None, asker: str = "this command") -> None:
    """:class:`RunConfigDiffers` (one line naming ``what`` and the settings that differ) unless the run in ``run``
    was trained on ``cfg``; the episode budget aside (a resumed run trains to ``cfg``'s)."""
    held = checkpoint.config_record(runs.load_config(run))
    changes = checkpoint.config_changes(held, checkpoint.config_record(cfg))
    if not changes:
        return
    shown = ", ".join(changes[:8]) + (f" and {len(changes) - 8} more" if len(changes) > 8 else "")
    raise RunConfigDiffers(
        f"{what or 'run'}: its run directory {run} holds a run of other settings than {asker} asks for ({shown}; "
        f"the run's value first): remove that folder to train it afresh, or choose another --out",
        changes,
    )


def train_or_resume(
    cfg: TrainConfig,
    run: Path,
    progress: bool = False,
    log: Any = None,
    checkpoint_every_s: float = 60.0,
    what: str | None = None,
    asker: str = "this command",
) -> dict[str, Any]:
    """Train ``cfg`` into ``run`` and evaluate it; a run with a checkpoint resumes from it (with ``cfg``'s
    budget), a finished run is reused, a folder with neither is started afresh. A finished or checkpointed run of
    other settings than ``cfg`` is refused (:class:`RunConfigDiffers` naming ``what``, the run, and the settings;
    ``asker``: who asks for ``cfg``, as the message says it). Returns the eval JSON."""
    say = log or (lambda msg: None)
    if is_finished(run):
        check_run_config(cfg, run, what, asker)
        say(f"{run}: done earlier, reused")
        return dict(json.loads((run / runs.EVAL).read_text()))
    if has_checkpoint(run):
        check_run_config(cfg, run, what, asker)
        say(f"{run}: resuming from its checkpoint")
        resumed = replace(runs.load_config(run), episodes=cfg.episodes)
        train(resumed, run, progress=progress, resume=True, checkpoint_every_s=checkpoint_every_s)
    else:
        if run.exists():
            shutil.rmtree(run)  # started but no checkpoint yet: nothing worth keeping
        train(cfg, run, progress=progress, checkpoint_every_s=checkpoint_every_s)
    return finish_run(run)
