"""Training checkpoints: one safetensors file, written atomically, never pickle.

``RUN/checkpoint.safetensors`` holds every array a resumed run needs (online and target networks, RMSProp state,
the filled part of the replay memory, the N vessels' states and episode accumulators, the current observations,
the best greedy policy so far) and, in its string metadata, a JSON document with the loop counters, the greedy
evaluation history and the numpy bit-generator states. Because it is one file replaced by rename, a kill at any
moment leaves either the previous checkpoint or the new one.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.core import BatchedCore
from usvnav.io import atomic_write_bytes
from usvnav.learners.base import Learner
from usvnav.learners.dqn import ReplayMemory
from usvnav.training.runs import RunError, metrics_lines

FORMAT = "usvnav-checkpoint-1"
FILENAME = "checkpoint.safetensors"


class CheckpointError(ValueError):
    """A checkpoint that is missing, unreadable or does not match the run's config."""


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
) -> None:
    from safetensors.numpy import save

    tensors: dict[str, NDArray[Any]] = dict(agent.tensors())
    tensors.update({f"replay.{k}": v for k, v in memory.state().items()})
    tensors.update({f"env.{k}": v for k, v in core.state_arrays().items()})
    tensors.update({"loop.obs": obs, "loop.ep_return": ep_return, "loop.ep_len": ep_len})
    if best_policy is not None:
        tensors.update({f"best.{k}": v for k, v in best_policy.items()})
    meta = {
        "format": FORMAT,
        "state": asdict(state),
        "rng": {name: g.bit_generator.state for name, g in rngs.items()} | {"env": core.rng.bit_generator.state},
    }
    blob = save({k: np.ascontiguousarray(v) for k, v in tensors.items()}, metadata={"usvnav": json.dumps(meta)})
    atomic_write_bytes(run / FILENAME, blob)


def read_checkpoint(run: Path) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
    """The tensors and the metadata of a run's checkpoint; :class:`CheckpointError` if unusable."""
    from safetensors import SafetensorError, safe_open

    path = Path(run) / FILENAME
    if not path.is_file():
        raise CheckpointError(f"{path} not found: the run has no checkpoint to resume from")
    try:
        with safe_open(str(path), framework="numpy") as f:
            raw_meta = (f.metadata() or {}).get("usvnav")
            tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 - safe_open has no __iter__
        meta = json.loads(raw_meta) if raw_meta else None
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: not a readable checkpoint ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a {FORMAT} file")
    return tensors, meta


def load_checkpoint(
    run: Path,
    agent: Learner,
    memory: ReplayMemory,
    core: BatchedCore,
    rngs: dict[str, np.random.Generator],
) -> Loaded:
    """Restore a checkpoint into freshly built objects of the same config; mismatches are clear errors."""
    tensors, meta = read_checkpoint(run)
    where = Path(run) / FILENAME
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
