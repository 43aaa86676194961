"""Training checkpoints: one safetensors file, written atomically, never pickle.

``RUN/checkpoint.safetensors`` holds every array a resumed run needs (online and target networks, RMSProp state,
the filled part of the replay memory, the N vessels' states and episode accumulators, the current observations,
the best greedy policy so far) and, in its string metadata, a JSON document with the loop counters, the greedy
evaluation history and the numpy bit-generator states. Because it is one file replaced by rename, a kill at any
moment leaves either the previous checkpoint or the new one.

Integrity: the metadata holds the SHA-256 of the whole file (``sha256``, computed with those 64 digits written as
zeros) and the run's resolved config (``config``, without the episode budget that ``--resume --episodes`` may
raise) with its SHA-256 (``config_sha256``, of its canonical JSON). Loading checks the file's hash and that every
tensor is finite; resuming checks that the run's config is still the recorded one (:class:`ConfigChanged` naming
the settings that differ, unless accepted: :func:`accepting_config_change`, what ``--accept-config-change`` does,
accepts it inside the resume, under the run's writer lock and after the checkpoint is checked and restored, and
the run's next checkpoint records it; nothing is rewritten before, so a refused resume leaves the checkpoint as
it was). Checkpoints written before these keys load as they are, their tensors checked finite. The tensors are not
bounded in magnitude as a policy's are (:data:`usvnav.training.runs.MAX_WEIGHT`): optimiser state may be large,
and the file's hash covers it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.core import BatchedCore
from usvnav.io import atomic_write_bytes
from usvnav.learners.base import Learner
from usvnav.learners.dqn import ReplayMemory
from usvnav.training.config import TrainConfig
from usvnav.training.runs import (
    CHECKPOINT,
    RunError,
    config_changes,
    config_record,
    config_sha256,
    is_sha256,
    load_config,
    metrics_lines,
    non_finite,
    write_config,
    writer_lock,
)

FORMAT = "usvnav-checkpoint-1"
FILENAME = CHECKPOINT


_UNSEALED = b"0" * 64
"""The ``sha256`` of a checkpoint's metadata while the file's own hash is computed."""
_ANCHOR = b'\\"sha256\\": \\"'
"""What precedes the hash in the file's header: the metadata's first key, inside the JSON string ``usvnav``."""


class CheckpointError(ValueError):
    """A checkpoint that is missing, unreadable, corrupted or does not match the run's config."""


class ConfigChanged(CheckpointError):
    """The run's config is not the one its checkpoint recorded (``config.json`` edited since): ``changes`` names
    the settings that differ."""

    def __init__(self, message: str, changes: list[str]) -> None:
        super().__init__(message)
        self.changes = changes


@dataclass
class LoopState:
    """Counters of a training run that a checkpoint must carry (besides arrays and generator states)."""

    episodes: int = 0
    env_steps: int = 0
    streak: int = 0
    next_eval: int = 0
    evals: list[dict[str, Any]] = field(default_factory=list)
    first_solved: int | None = None
    solved: bool = False
    wall_before_s: float = 0.0
    """Wall time spent by earlier processes of this run (a resumed run's clock continues)."""
    best_rank: int = 0
    best_steps: int | None = None
    """The episode length of the kept network's greedy rollout (``TrainConfig.keep_best``: the shortest that
    solved the task)."""
    """The best greedy outcome so far, whose network an unsolved run keeps: 2 solved the task, 1 arrived
    collision-free without solving it (a formation out of shape), 0 none."""


class Loaded(NamedTuple):
    state: LoopState
    obs: NDArray[np.float32]
    ep_return: NDArray[np.float64]
    ep_len: NDArray[np.int64]
    best_policy: dict[str, NDArray[np.float32]] | None


def save_checkpoint(
    run: Path,
    state: LoopState,
    agent: Learner,
    memory: ReplayMemory,
    core: BatchedCore,
    rngs: dict[str, np.random.Generator],
    obs: NDArray[np.float32],
    ep_return: NDArray[np.float64],
    ep_len: NDArray[np.int64],
    best_policy: dict[str, NDArray[np.float32]] | None,
    config: TrainConfig | None = None,
) -> None:
    """Write the run's checkpoint; ``config``: the run's config, recorded to be checked on resume."""
    tensors: dict[str, NDArray[Any]] = dict(agent.tensors())
    tensors.update({f"replay.{k}": v for k, v in memory.state().items()})
    tensors.update({f"env.{k}": v for k, v in core.state_arrays().items()})
    tensors.update({"loop.obs": obs, "loop.ep_return": ep_return, "loop.ep_len": ep_len})
    if best_policy is not None:
        tensors.update({f"best.{k}": v for k, v in best_policy.items()})
    meta: dict[str, Any] = {
        "format": FORMAT,
        "state": asdict(state),
        "rng": {name: g.bit_generator.state for name, g in rngs.items()} | {"env": core.rng.bit_generator.state},
    }
    if config is not None:
        record = config_record(config)
        meta.update(config=record, config_sha256=config_sha256(record))
    _write(run, tensors, meta)


def _write(run: Path, tensors: dict[str, NDArray[Any]], meta: dict[str, Any]) -> None:
    """The checkpoint file of ``tensors`` and ``meta``, sealed with its own SHA-256, written atomically."""
    from safetensors.numpy import save

    meta = {"sha256": _UNSEALED.decode(), **{k: v for k, v in meta.items() if k != "sha256"}}  # the first key
    blob = save({k: np.ascontiguousarray(v) for k, v in tensors.items()}, metadata={"usvnav": json.dumps(meta)})
    at = blob.find(_ANCHOR + _UNSEALED, 8, 8 + int.from_bytes(blob[:8], "little"))
    if at < 0:  # pragma: no cover - safetensors wrote its header in another form
        raise AssertionError("cannot seal the checkpoint: its hash is not where the header keeps it")
    at += len(_ANCHOR)
    view = memoryview(blob)  # one copy of a large replay memory, not two
    sealed = b"".join((view[:at], hashlib.sha256(blob).hexdigest().encode(), view[at + 64 :]))
    del view, blob
    atomic_write_bytes(run / FILENAME, sealed)


def check_config(run: Path, meta: dict[str, Any], cfg: TrainConfig, accept: bool = False) -> list[str]:
    """:class:`ConfigChanged` if ``cfg`` is not the config that the checkpoint ``meta`` of ``run`` recorded
    (checkpoints written before the record pass); ``accept``: the changes instead (none: the same config)."""
    if "config_sha256" not in meta:
        return []
    record = config_record(cfg)
    if config_sha256(record) == meta["config_sha256"]:
        return []
    recorded = meta.get("config")
    changes = config_changes(recorded, record) if isinstance(recorded, dict) else ["(the recorded config is lost)"]
    if accept:
        return changes
    shown = ", ".join(changes[:8]) + (f" and {len(changes) - 8} more" if len(changes) > 8 else "")
    raise ConfigChanged(
        f"config.json of run {run} changed since its last checkpoint and does not match it: {shown}; resume with "
        "--accept-config-change to train on the edited settings",
        changes,
    )


ACCEPT_ENV = "USVNAV_ACCEPT_CONFIG_CHANGE"
"""The run directories (a JSON list of absolute paths) whose resume trains on a config other than the one their
checkpoint recorded, set by :func:`accepting_config_change`: an environment variable, so that the members of a
population, trained in processes of their own, inherit it."""


@contextlib.contextmanager
def accepting_config_change(run: str | Path) -> Iterator[None]:
    """Within: a resume of ``run`` (or of a member of its population, ``run/members/K``) whose ``config.json`` was
    edited since its checkpoint trains on the edited config instead of raising :class:`ConfigChanged` (``usvnav
    train ... --resume RUN --accept-config-change``). The acceptance is part of the resume: :func:`load_checkpoint`
    makes it under the run's writer lock, after the checkpoint's hash is checked, and says what changed on stderr
    once the checkpoint is restored into the edited config's objects; the run's next checkpoint records the
    config. Nothing is written before, so a resume that is refused (another process writing the run, a checkpoint
    that does not fit the edited config, a run of another kind) leaves the checkpoint as it was."""
    before = os.environ.get(ACCEPT_ENV)
    os.environ[ACCEPT_ENV] = json.dumps(sorted(_accepted() | {str(Path(run).resolve())}))
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(ACCEPT_ENV, None)
        else:
            os.environ[ACCEPT_ENV] = before


def _accepted() -> set[str]:
    try:
        listed = json.loads(os.environ.get(ACCEPT_ENV) or "[]")
    except ValueError:
        return set()
    return {str(v) for v in listed} if isinstance(listed, list) else set()


def config_change_accepted(run: Path) -> bool:
    """Whether a resume of ``run`` may train on an edited config (:func:`accepting_config_change`)."""
    here = Path(run).resolve()
    mine = {str(here)} | ({str(here.parent.parent)} if here.parent.name == "members" else set())
    return bool(mine & _accepted())


def accept_config_change(run: Path, cfg: TrainConfig) -> list[str]:
    """Record ``cfg`` as the config of the checkpoint of ``run`` now, rewriting it (under the run's writer lock:
    :class:`RunError` while another process writes the run); the changes accepted (none: nothing was rewritten; a
    checkpoint without a recorded config gets one). ``--accept-config-change`` does not rewrite the checkpoint
    before the resume: :func:`accepting_config_change`."""
    with writer_lock(Path(run), new=False):
        tensors, meta = read_checkpoint(run)
        changes = check_config(run, meta, cfg, accept=True)
        if not changes and "config_sha256" in meta:
            return []
        record = config_record(cfg)
        meta.update(config=record, config_sha256=config_sha256(record))
        _write(run, tensors, meta)
    return changes


def read_checkpoint(run: Path) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
    """The tensors and the metadata of a run's checkpoint, checked against its SHA-256 (if it records one) and
    checked finite; :class:`CheckpointError` if unusable."""
    from safetensors import SafetensorError, safe_open

    path = Path(run) / FILENAME
    if not path.is_file():
        raise CheckpointError(f"{path} not found: the run has no checkpoint to resume from")
    try:
        with safe_open(str(path), framework="numpy") as f:
            raw_meta = (f.metadata() or {}).get("usvnav")
            meta = json.loads(raw_meta) if raw_meta else None
            if isinstance(meta, dict) and meta.get("format") == FORMAT:
                _verify(path, meta)
            tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 - safe_open has no __iter__
    except (SafetensorError, OSError, ValueError) as exc:
        if isinstance(exc, CheckpointError):
            raise
        raise CheckpointError(f"{path}: not a readable checkpoint ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a {FORMAT} file")
    bad = non_finite(tensors)
    if bad is not None:
        raise CheckpointError(
            f"checkpoint {path} is corrupted: tensor {bad[0]!r} holds {bad[1]} NaN or infinite values"
        )
    return tensors, meta


def _verify(path: Path, meta: dict[str, Any]) -> None:
    """:class:`CheckpointError` unless the file ``path`` hashes to the ``sha256`` of its metadata ``meta``
    (computed with those 64 digits as zeros); a checkpoint written before the hash passes."""
    if "sha256" not in meta:
        return
    corrupted = CheckpointError(
        f"checkpoint {path} is corrupted: its SHA-256 does not match the one recorded in it (restore it from a "
        "copy, or train the run again)"
    )
    recorded = meta["sha256"]
    if not is_sha256(recorded):
        raise corrupted
    h = hashlib.sha256()
    with open(path, "rb") as f:
        head = f.read(8)
        header = f.read(int.from_bytes(head, "little"))
        at = header.find(_ANCHOR)
        if at < 0 or header[at + len(_ANCHOR) : at + len(_ANCHOR) + 64] != recorded.encode():
            raise corrupted
        at += len(_ANCHOR)
        for part in (head, header[:at], _UNSEALED, header[at + 64 :]):
            h.update(part)
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    if h.hexdigest() != recorded:
        raise corrupted


def load_checkpoint(
    run: Path,
    agent: Learner,
    memory: ReplayMemory,
    core: BatchedCore,
    rngs: dict[str, np.random.Generator],
    cfg: TrainConfig | None = None,
) -> Loaded:
    """Restore a checkpoint into freshly built objects of the same config; mismatches are clear errors. With
    ``cfg`` (the config to train on), a config other than the one the checkpoint recorded is
    :class:`ConfigChanged`, before anything is restored, unless :func:`accepting_config_change` accepts it."""
    tensors, meta = read_checkpoint(run)
    where = Path(run) / FILENAME
    changes = [] if cfg is None else check_config(Path(run), meta, cfg, accept=config_change_accepted(Path(run)))
    try:
        agent.load_tensors(tensors)
        memory.load_state({k[len("replay.") :]: v for k, v in tensors.items() if k.startswith("replay.")})
        n = core.num_envs
        for key in ("loop.obs", "loop.ep_return", "loop.ep_len"):
            if key not in tensors or tensors[key].shape[0] != n:
                raise ValueError(f"tensor {key!r} does not match num_envs = {n}")
        core.load_state_arrays({k: tensors[f"env.{k}"] for k in core.state_arrays()})
        if tensors["loop.obs"].shape != (n, agent.obs_dim):
            raise ValueError(f"observations have shape {tensors['loop.obs'].shape}, expected ({n}, {agent.obs_dim})")
        for name, g in rngs.items():
            g.bit_generator.state = meta["rng"][name]
        core.rng.bit_generator.state = meta["rng"]["env"]
        state = LoopState(**meta["state"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{where}: does not match the run's config ({exc})") from None
    best = {k[len("best.") :]: v for k, v in tensors.items() if k.startswith("best.")} or None
    if best is not None and "best_rank" not in meta["state"]:
        state.best_rank = 2  # written before the rank: a kept network was one that solved the task
    if changes:  # accepted (accepting_config_change), and the checkpoint fits the edited config
        if config_record(load_config(run)) != config_record(cfg):  # a population's member: its config.json too
            write_config(Path(run), cfg)
        print(f"usvnav: training {run} on its edited config: {', '.join(changes)}", file=sys.stderr, flush=True)
    return Loaded(state, tensors["loop.obs"], tensors["loop.ep_return"], tensors["loop.ep_len"], best)


def truncate_metrics(path: Path, episodes: int) -> None:
    """Keep the header and the first ``episodes`` rows of ``metrics.csv`` (rows past the checkpoint are redone)."""
    if not path.is_file():
        raise CheckpointError(f"{path} not found: cannot resume a run without its metrics")
    try:
        kept = metrics_lines(path, episodes)  # before anything trains: a bad row is named now, not at the end
    except RunError as exc:
        raise CheckpointError(str(exc)) from None
    atomic_write_bytes(path, b"\n".join(kept) + b"\n")
