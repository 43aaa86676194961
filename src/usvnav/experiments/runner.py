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


def is_finished(run: Path) -> bool:
    """A run that trained to its end and was evaluated (its ``eval.json`` and ``summary.json`` are written last)."""
    return (run / runs.EVAL).is_file() and (run / runs.SUMMARY).is_file()


def has_checkpoint(run: Path) -> bool:
    return (run / checkpoint.FILENAME).is_file()


def train_or_resume(
    cfg: TrainConfig, run: Path, progress: bool = False, log: Any = None, checkpoint_every_s: float = 60.0
) -> dict[str, Any]:
    """Train ``cfg`` into ``run`` and evaluate it; a run with a checkpoint resumes from it (with ``cfg``'s
    budget), a finished run is reused, a folder with neither is started afresh. Returns the eval JSON."""
    say = log or (lambda msg: None)
    if is_finished(run):
        say(f"{run}: done earlier, reused")
        return dict(json.loads((run / runs.EVAL).read_text()))
    if has_checkpoint(run):
        say(f"{run}: resuming from its checkpoint")
        resumed = replace(runs.load_config(run), episodes=cfg.episodes)
        train(resumed, run, progress=progress, resume=True, checkpoint_every_s=checkpoint_every_s)
    else:
        if run.exists():
            shutil.rmtree(run)  # started but no checkpoint yet: nothing worth keeping
        train(cfg, run, progress=progress, checkpoint_every_s=checkpoint_every_s)
    return finish_run(run)
