"""A run directory: the names of its files, and reading and writing its config and policy.

``RUN/config.json`` (the resolved :class:`usvnav.training.config.TrainConfig`), ``metrics.csv`` (one row per episode),
``policy.safetensors`` + ``policy.json`` (the trained online network and its metadata), ``checkpoint.safetensors``
(everything to resume, :mod:`usvnav.training.checkpoint`), ``summary.json``, and after evaluation ``eval.json`` and the
figures. Nothing is pickled; every write is atomic.

Integrity: ``policy.json`` holds the SHA-256 of ``policy.safetensors`` (``sha256``; the pair is written as one
unit), checked whenever a policy is loaded, and every tensor loaded is checked finite; a file that fails either is
refused in one line naming it (:class:`RunError`). Policies written before the hash (no ``sha256``) still load,
their tensors checked finite.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.io import atomic_write_files, atomic_write_json, json_bytes
from usvnav.learners.base import Learner, Policy
from usvnav.training.config import TrainConfig

CONFIG = "config.json"
METRICS = "metrics.csv"
POLICY = "policy.safetensors"
POLICY_META = "policy.json"
SUMMARY = "summary.json"
EVAL = "eval.json"
METRICS_COLUMNS = ("episode", "steps", "return", "success", "collision", "wall_s")
POLICY_FORMAT = "usvnav-policy-1"


class RunError(ValueError):
    """A run directory that cannot be used (missing, malformed or corrupted files); one line naming the problem."""


def sha256_hex(data: bytes) -> str:
    """The SHA-256 of ``data``, as 64 lowercase hex digits."""
    return hashlib.sha256(data).hexdigest()


def is_sha256(value: Any) -> bool:
    """Whether ``value`` is a SHA-256 as written in the metadata (64 lowercase hex digits)."""
    return isinstance(value, str) and len(value) == 64 and all(c in "0123456789abcdef" for c in value)


def non_finite(tensors: dict[str, NDArray[Any]]) -> tuple[str, int] | None:
    """The first tensor (in name order) holding NaN or infinite values, and how many; None if all are finite."""
    for name in sorted(tensors):
        t = np.asarray(tensors[name])
        if np.issubdtype(t.dtype, np.floating):
            bad = int(t.size - np.count_nonzero(np.isfinite(t)))
            if bad:
                return name, bad
    return None


LOCK = ".lock"
"""The advisory lock a writing process holds on its run directory (released by the OS when it exits)."""


@contextlib.contextmanager
def writer_lock(run: Path, new: bool) -> Iterator[None]:
    """Hold the run directory ``run`` for writing: a second writer, on the same run or a new one in the same
    folder, gets a :class:`RunError` instead of interleaving its files with ours. The lock is ``fcntl``-style
    (filelock): a process killed with the lock held leaves nothing that blocks ``--resume``. ``new``: the folder
    is created, and one that exists holding files but no run is refused (nothing of the user's is written into)."""
    from filelock import FileLock, Timeout

    if new and run.is_dir() and not (run / CONFIG).exists() and any(p.name != LOCK for p in run.iterdir()):
        raise RunError(f"{run} exists and holds files but no run; choose an empty or new --out")
    created = new and not run.exists()
    if new:
        run.mkdir(parents=True, exist_ok=True)
    elif not run.is_dir():
        raise RunError(f"run directory {run} not found")
    lock = FileLock(run / LOCK)
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise RunError(
            f"run directory {run} is being written by another usvnav process; wait for it or choose another --out"
        ) from None
    try:
        yield
    except BaseException:
        if created and all(p.name == LOCK for p in run.iterdir()):  # failed before writing: leave no trace
            lock.release()
            (run / LOCK).unlink(missing_ok=True)
            run.rmdir()
        raise
    finally:
        lock.release()


def metrics_lines(path: Path, rows: int | None = None) -> list[bytes]:
    """The header and the first ``rows`` episode rows (None: all) of a run's ``metrics.csv``, checked line by line
    (the columns, episode numbers 1, 2, ..., whole step counts, finite returns and times, 0/1 outcomes):
    :class:`RunError` naming the file and line of the first problem. A last line cut short by a kill (no newline)
    is not a row."""
    if not path.is_file():
        raise RunError(f"{path} not found")
    lines = path.read_bytes().split(b"\n")[:-1]
    if not lines:
        raise RunError(f"{path} is empty: it has no header ({','.join(METRICS_COLUMNS)})")
    if lines[0].decode(errors="replace").strip() != ",".join(METRICS_COLUMNS):
        raise RunError(f"{path}:1: the header must be {','.join(METRICS_COLUMNS)}")
    body = lines[1:] if rows is None else lines[1 : rows + 1]
    if rows is not None and len(body) < rows:
        raise RunError(f"{path} has {len(body)} episode rows, the run's checkpoint expects {rows}")
    for k, line in enumerate(body, start=1):
        problem = _metrics_row_problem(line, k)
        if problem:
            raise RunError(f"{path}:{k + 1}: {problem}")
    return [lines[0], *body]


def _metrics_row_problem(line: bytes, episode: int) -> str | None:
    fields = line.decode(errors="replace").strip().split(",")
    if len(fields) != len(METRICS_COLUMNS):
        return f"expected {len(METRICS_COLUMNS)} comma-separated values, got {len(fields)}"
    try:
        ep, steps, ret, succ, coll, wall = int(fields[0]), int(fields[1]), *(float(v) for v in fields[2:])
    except ValueError:
        return f"not a number in {line.decode(errors='replace').strip()!r}"
    if ep != episode:
        return f"episode {ep} where {episode} was expected"
    if steps < 1 or not (np.isfinite(ret) and np.isfinite(wall) and wall >= 0) or {succ, coll} - {0.0, 1.0}:
        return f"values out of range in {line.decode(errors='replace').strip()!r}"
    return None


def read_metrics(path: Path) -> dict[str, NDArray[np.float64]]:
    """The columns of a run's ``metrics.csv`` as float arrays (checked: :func:`metrics_lines`)."""
    lines = metrics_lines(path)
    table = np.array([ln.split(b",") for ln in lines[1:]], dtype=np.float64).reshape(-1, len(METRICS_COLUMNS))
    return {name: table[:, k] for k, name in enumerate(METRICS_COLUMNS)}


def write_config(run: Path, cfg: TrainConfig) -> None:
    atomic_write_json(run / CONFIG, cfg.to_json())


def load_config(run_dir: str | Path) -> TrainConfig:
    """The run's resolved config (either ``config.json`` layout); :class:`RunError` naming the problem."""
    path = Path(run_dir) / CONFIG
    if not Path(run_dir).is_dir():
        raise RunError(f"run directory not found: {run_dir}")
    if not path.is_file():
        raise RunError(f"{path} not found: not a usvnav run directory")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunError(f"{path}: not readable JSON ({exc})") from None
    missing = missing_sections(data)
    if missing:
        raise RunError(
            f"{path}: the {' and '.join(missing)} section{'s are' if len(missing) > 1 else ' is'} missing; a run's "
            "config.json holds every setting of the run (restore it rather than let the defaults stand in)"
        )
    try:
        return TrainConfig.from_json(data)
    except (ValueError, TypeError) as exc:
        raise RunError(f"{path}: {exc}") from None


def missing_sections(data: Any) -> list[str]:
    """The sections a ``config.json`` of the nested layout (``format`` given) lacks: ``env`` and its learner's
    (``dqn``, or ``sac`` for ``"algo": "sac"``), which every such file has held; :meth:`TrainConfig.from_json`
    would fill them with defaults, training or evaluating on other settings than the run's. The flat layout of
    usvnav 0.1 has no sections (:func:`usvnav.training.config._migrate_flat`)."""
    if not isinstance(data, dict) or "format" not in data:
        return []
    learner = "sac" if data.get("algo") == "sac" else "dqn"
    return [name for name in ("env", learner) if name not in data]


def read_policy_tensors(path: Path, what: str) -> dict[str, NDArray[np.float32]]:
    """The tensors of a ``policy.safetensors`` (safetensors only, never pickle), checked against the SHA-256 its
    ``policy.json`` records (if it records one) and checked finite; :class:`RunError` if unusable."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    lead = "" if what == str(path) else f"{what}: "
    if not path.is_file():
        raise RunError(f"{what}: {path} not found")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RunError(f"{lead}{path}: not readable ({exc.strerror or exc})") from None
    recorded = policy_sha256(path.with_name(POLICY_META), lead)
    if recorded is not None and sha256_hex(data) != recorded:
        raise RunError(
            f"{lead}policy {path} is corrupted: its SHA-256 does not match {POLICY_META} "
            "(restore both files from a copy, or train again)"
        )
    try:
        tensors: dict[str, NDArray[np.float32]] = load(data)
    except (SafetensorError, OSError, ValueError) as exc:
        raise RunError(f"{what}: not a readable safetensors file ({exc})") from None
    bad = non_finite(tensors)
    if bad is not None:
        raise RunError(f"{lead}policy {path} is corrupted: tensor {bad[0]!r} holds {bad[1]} NaN or infinite values")
    return tensors


def policy_sha256(meta_path: Path, lead: str = "") -> str | None:
    """The SHA-256 of ``policy.safetensors`` that its ``policy.json`` records; None for a policy written before
    the hash (or without its ``policy.json``). :class:`RunError` for a ``policy.json`` that is not readable."""
    if not meta_path.is_file():
        return None
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunError(f"{lead}{meta_path}: not readable JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise RunError(f"{lead}{meta_path}: must be a JSON object, got {type(meta).__name__}")
    if "sha256" not in meta:
        return None
    if not is_sha256(meta["sha256"]):
        raise RunError(f"{lead}{meta_path}: sha256 must be 64 lowercase hex digits, got {meta['sha256']!r}")
    return str(meta["sha256"])


def load_agent(run_dir: str | Path, cfg: TrainConfig) -> Learner:
    """A learner of run ``cfg`` holding the run's trained online network (from ``policy.safetensors``; a torch
    learner on the CPU): what ``--init-from`` continues training from. To act only, :func:`load_policy`."""
    path = Path(run_dir) / POLICY
    if not path.is_file():
        raise RunError(f"{path} not found: the run has no trained policy yet")
    from usvnav.envs import N_ACTIONS
    from usvnav.training.learner import make_learner

    agent = make_learner(cfg, cfg.env.obs_dim, N_ACTIONS[cfg.kind], np.random.default_rng(0), "cpu")
    load_policy_into(agent, path, str(path))
    return agent


SHIPPED_GENERALIST = Path(__file__).resolve().parents[1] / "policies" / "generalist"
"""The generalist that ships with the package (a run directory: config, policy, provenance)."""


def load_policy(run_dir: str | Path | None = None, cfg: TrainConfig | None = None) -> Policy:
    """The trained policy of a run directory, for acting (numpy, no torch; ``policy.config`` is the run's
    config); None: the shipped generalist. :class:`RunError` naming what is missing or malformed."""
    from usvnav.envs import ACTION_DIMS, N_ACTIONS

    if run_dir is None:
        if not (SHIPPED_GENERALIST / POLICY).is_file():
            raise RunError("no shipped generalist policy in this install: give a run directory")
        run_dir = SHIPPED_GENERALIST
    cfg = cfg or load_config(run_dir)
    path = Path(run_dir) / POLICY
    if not path.is_file():
        raise RunError(f"{path} not found: the run has no trained policy yet")
    tensors = read_policy_tensors(path, str(path))
    if cfg.algo == "sac":
        head, extra = "gaussian", {"action_dim": ACTION_DIMS[cfg.kind]}
    elif cfg.dqn.backend == "torch":
        head, extra = ("dueling" if cfg.dqn.dueling else "trunk"), {}
    else:
        joint = N_ACTIONS[cfg.kind]
        head, extra = "mlp", {"branches": round(joint ** (1.0 / cfg.dqn.factored)) if cfg.dqn.factored else 0}
    try:
        policy = Policy(head, tensors, N_ACTIONS[cfg.kind], **extra)  # type: ignore[arg-type]
    except ValueError as exc:
        raise RunError(f"{path}: {exc}") from None
    if policy.obs_dim != cfg.env.obs_dim:
        raise RunError(f"{path}: the network takes {policy.obs_dim} inputs, the run's task has {cfg.env.obs_dim}")
    policy.config, policy.source = cfg, str(run_dir)
    return policy


def load_generalist(run_dir: str | Path | None = None) -> Policy:
    """:func:`load_policy` of a generalist run (None: the shipped one); :class:`RunError` for another task."""
    policy = load_policy(run_dir)
    if policy.config.kind != "generalist":
        raise RunError(f"{run_dir}: a {policy.config.kind} run, not a generalist")
    return policy


def load_policy_into(agent: Any, path: Path, what: str) -> None:
    """Online network from a policy file (shapes must match the agent's); :class:`RunError` naming ``what``."""
    tensors = read_policy_tensors(path, what)
    try:
        agent.online.load_state_dict(tensors)
    except ValueError as exc:
        raise RunError(f"{what}: {exc}") from None


def save_policy(
    out: Path, tensors: dict[str, NDArray[np.float32]], cfg: TrainConfig, agent: Any, env_steps: int, episodes: int
) -> None:
    """``policy.safetensors`` (the online network, torch ``nn.Sequential`` names) + ``policy.json`` (its metadata
    and its SHA-256), written as one unit (:func:`usvnav.io.atomic_write_files`: both files or neither)."""
    from safetensors.numpy import save

    meta: dict[str, Any] = {
        "format": POLICY_FORMAT,
        "kind": cfg.kind,
        "algo": cfg.algo,
        "preset": cfg.preset,
        "map": cfg.map,
        "speed": cfg.env.speed,
        "network": [int(v) for v in agent.online.sizes],  # the layer widths (9 outputs when factored)
        "n_actions": agent.n_actions,
        "activation": "relu",
        "env_steps": env_steps,
        "episodes": episodes,
        "updates": agent.updates,
    }
    # One metadata key: safetensors stores its metadata map in arbitrary order, so several keys would make two
    # identical policies differ byte for byte.
    blob = save(
        {k: np.ascontiguousarray(v) for k, v in tensors.items()}, metadata={"usvnav": json.dumps(meta, sort_keys=True)}
    )
    atomic_write_files({out / POLICY: blob, out / POLICY_META: json_bytes({**meta, "sha256": sha256_hex(blob)})})
