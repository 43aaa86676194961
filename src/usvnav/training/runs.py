"""A run directory: the names of its files, and reading and writing its config and policy.

``RUN/config.json`` (the resolved :class:`usvnav.training.config.TrainConfig`), ``metrics.csv`` (one row per episode),
``policy.safetensors`` + ``policy.json`` (the trained online network and its metadata), ``checkpoint.safetensors``
(everything to resume, :mod:`usvnav.training.checkpoint`), ``summary.json``, and after evaluation ``eval.json`` and the
figures. Nothing is pickled; every write is atomic.

Integrity: ``policy.json`` holds the SHA-256 of ``policy.safetensors`` (``sha256``; the pair is written as one
unit) and of the run's config (``config_sha256``, of :func:`config_record`'s canonical JSON: the config without
the episode budget, as the checkpoint records it), both checked whenever a policy is loaded; every tensor loaded is
checked finite and within :data:`MAX_WEIGHT`. A file that fails any check is refused in one line naming it
(:class:`RunError`). Neither check can be skipped by deleting what records it: ``policy.json`` itself is required
beside every ``policy.safetensors`` (usvnav has always written the two together), and a policy written with the
config hash also records it in the safetensors header (covered by the file's hash), so a ``policy.json`` without
``sha256`` or ``config_sha256`` is refused for it. Policies written before the hashes (neither key, a header
without ``config_sha256``: ``tests/data/legacy_runs``) still load, their tensors checked finite and bounded.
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

from usvnav.io import atomic_write_files, atomic_write_json, json_bytes, strict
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


MAX_WEIGHT = 1e6
"""The largest magnitude a weight of a policy's network may have. Trained networks stay far below it (the shipped
generalist's largest absolute weight is 2.8, the policies the tests train below 10; ``tests/test_integrity.py`` prints
them); a value beyond it is a corrupted or foreign file, whose products overflow float32 into warnings and
nonsense actions. Not applied to a checkpoint's optimiser state (Adam's second moments may be large), which its
own hash covers."""


def non_finite(tensors: dict[str, NDArray[Any]]) -> tuple[str, int] | None:
    """The first tensor (in name order) holding NaN or infinite values, and how many; None if all are finite."""
    for name in sorted(tensors):
        t = np.asarray(tensors[name])
        if np.issubdtype(t.dtype, np.floating):
            bad = int(t.size - np.count_nonzero(np.isfinite(t)))
            if bad:
                return name, bad
    return None


def beyond_bound(tensors: dict[str, NDArray[Any]], bound: float = MAX_WEIGHT) -> tuple[str, float] | None:
    """The first tensor (in name order) holding a value of magnitude above ``bound``, and its largest magnitude;
    None if all are within it (call after :func:`non_finite`)."""
    for name in sorted(tensors):
        t = np.asarray(tensors[name])
        if np.issubdtype(t.dtype, np.floating) and t.size:
            top = float(np.max(np.abs(t)))
            if top > bound:
                return name, top
    return None


def config_record(cfg: TrainConfig) -> dict[str, Any]:
    """What a checkpoint and a policy record of their run's config: the resolved config as ``config.json`` holds
    it, without the episode budget (which ``--resume --episodes`` may raise, and on which no network depends)."""
    record: dict[str, Any] = strict(cfg.to_json())
    record.pop("episodes", None)
    return record


def config_sha256(record: dict[str, Any]) -> str:
    """The SHA-256 of a config record's canonical JSON (sorted keys, no spaces)."""
    return sha256_hex(json.dumps(record, sort_keys=True, separators=(",", ":"), allow_nan=False).encode())


def _shown(value: Any) -> str:
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= 40 else text[:37] + "..."


def config_changes(recorded: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """The differences between two config records, one per dotted key: ``env.speed 30.0 -> 50.0``, ``env
    (section missing)``, ``seed (missing)``, ``keep_best (new: true)``."""
    changes = []
    for key in sorted(set(recorded) | set(now)):
        old, new = recorded.get(key, KeyError), now.get(key, KeyError)
        if old is KeyError:
            changes.append(f"{key} (new: {_shown(new)})")
        elif new is KeyError:
            changes.append(f"{key} ({'section ' if isinstance(old, dict) else ''}missing)")
        elif isinstance(old, dict) and isinstance(new, dict):
            changes += [f"{key}.{c}" for c in config_changes(old, new)]
        elif old != new or type(old) is not type(new):
            changes.append(f"{key} {_shown(old)} -> {_shown(new)}")
    return changes


CHECKPOINT = "checkpoint.safetensors"
"""A run's checkpoint (:mod:`usvnav.training.checkpoint` writes and reads it)."""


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
    ``policy.json`` records, finite and within :data:`MAX_WEIGHT`; :class:`RunError` if unusable."""
    return read_policy(path, what)[0]


def read_policy(path: Path, what: str) -> tuple[dict[str, NDArray[np.float32]], str | None]:
    """:func:`read_policy_tensors`, and the SHA-256 of the config the policy was trained with (``config_sha256``;
    None: a policy written before it). ``policy.json`` must be there; a policy whose header records the config's
    hash (every one written since) must have both hashes in it."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    lead = "" if what == str(path) else f"{what}: "
    if not path.is_file():
        raise RunError(f"{what}: {path} not found")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RunError(f"{lead}{path}: not readable ({exc.strerror or exc})") from None
    meta_path = path.with_name(POLICY_META)
    meta = read_policy_meta(meta_path, lead)
    header = _header_meta(data)
    sealed = header.get("config_sha256")  # in the file's own bytes: no edit of policy.json removes it
    if "sha256" in meta:
        if sha256_hex(data) != meta["sha256"]:
            raise RunError(
                f"{lead}policy {path} is corrupted: its SHA-256 does not match {POLICY_META} "
                "(restore both files from a copy, or train again)"
            )
    elif sealed is not None or "config_sha256" in meta:
        raise RunError(
            f"{lead}{meta_path}: sha256 missing: the policy's integrity cannot be checked (a policy of this format "
            f"records it); restore {POLICY_META} from a copy of the run, or train again"
        )
    try:
        tensors: dict[str, NDArray[np.float32]] = load(data)
    except (SafetensorError, OSError, ValueError) as exc:
        raise RunError(f"{what}: not a readable safetensors file ({exc})") from None
    bad = non_finite(tensors)
    if bad is not None:
        raise RunError(f"{lead}policy {path} is corrupted: tensor {bad[0]!r} holds {bad[1]} NaN or infinite values")
    huge = beyond_bound(tensors)
    if huge is not None:
        raise RunError(
            f"{lead}policy {path} is corrupted: tensor {huge[0]!r} holds values of magnitude {huge[1]:.0e}, beyond "
            "any trained network's"
        )
    recorded = meta.get("config_sha256")
    if sealed is not None and recorded != sealed:  # the hash matched: the header is the policy's own
        what_is = "config_sha256 missing" if recorded is None else "its config_sha256 does not match the policy's"
        raise RunError(f"{lead}{meta_path}: {what_is}; restore {POLICY_META} from a copy of the run, or train again")
    return tensors, recorded


def _header_meta(data: bytes) -> dict[str, Any]:
    """The ``usvnav`` metadata a safetensors file's header holds (JSON; empty if it holds none or the header is
    not readable, which :func:`safetensors.numpy.load` then reports)."""
    try:
        n = int.from_bytes(data[:8], "little")
        if not 0 < n <= len(data) - 8:
            return {}
        raw = json.loads(data[8 : 8 + n]).get("__metadata__", {}).get("usvnav")
        meta = json.loads(raw) if isinstance(raw, str) else None
    except (ValueError, AttributeError, UnicodeDecodeError):
        return {}
    return meta if isinstance(meta, dict) else {}


def read_policy_meta(meta_path: Path, lead: str = "") -> dict[str, Any]:
    """A ``policy.json``, its hashes checked for form (``sha256`` and ``config_sha256``: 64 lowercase hex digits,
    if given); :class:`RunError` if it is missing (a ``policy.safetensors`` has always been written with it: without
    it nothing can check the policy) or not readable."""
    if not meta_path.is_file():
        raise RunError(
            f"{lead}{meta_path.parent}: {POLICY_META} missing: the policy's integrity cannot be checked; restore it "
            f"beside {POLICY} from a copy of the run, or train again"
        )
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunError(f"{lead}{meta_path}: not readable JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise RunError(f"{lead}{meta_path}: must be a JSON object, got {type(meta).__name__}")
    for key in ("sha256", "config_sha256"):
        if key in meta and not is_sha256(meta[key]):
            raise RunError(f"{lead}{meta_path}: {key} must be 64 lowercase hex digits, got {meta[key]!r}")
    return meta


def policy_config_sha256(run: Path, cfg: TrainConfig) -> str:
    """The ``config_sha256`` a policy of run ``run`` trained with ``cfg`` records: the SHA-256 of the canonical JSON
    (:func:`config_sha256`) of ``run``'s ``config.json`` as parsed, without ``episodes``, when that file holds
    ``cfg`` (so that a later usvnav that adds a setting, with its default, does not orphan the policy), else of
    :func:`config_record` of ``cfg``."""
    record = config_record(cfg)
    try:
        if config_record(load_config(run)) == record:
            return config_sha256(_file_record(run))
    except (RunError, ValueError, TypeError):
        pass
    return config_sha256(record)


def _file_record(run: Path) -> dict[str, Any]:
    """``run``'s ``config.json`` as parsed, without ``episodes`` (the file was read by :func:`load_config`)."""
    data = json.loads((run / CONFIG).read_text(encoding="utf-8"))
    data.pop("episodes", None)
    return data  # type: ignore[no-any-return]


def check_policy_config(run: Path, recorded: str, policy: Path) -> None:
    """:class:`RunError` unless ``run``'s ``config.json`` is the config the policy ``policy`` was trained with (its
    ``config_sha256`` ``recorded``): the file as written (:func:`policy_config_sha256`), or one that resolves to
    the same config; a population's policy is one of its members': theirs. The settings that changed are named
    when a checkpoint of the run still records the policy's config."""
    cfg = load_config(run)
    raw = _file_record(run)
    candidates = [(run, raw, cfg)]
    if cfg.population > 1:
        from usvnav.training.members import member_config, member_dir, member_seed

        candidates += [
            (member_dir(run, k), {**raw, "population": 1, "seed": member_seed(cfg.seed, k)}, member_config(cfg, k))
            for k in range(cfg.population)
        ]
    for _, form, c in candidates:
        for record in (form, config_record(c)):
            with contextlib.suppress(ValueError, TypeError):  # NaN in the file: no match
                if config_sha256(record) == recorded:
                    return
    changes = None
    for where, _, c in candidates:
        changes = _changes_since(where, recorded, config_record(c))
        if changes is not None:
            break
    if changes:
        shown = ": " + ", ".join(changes[:8]) + (f" and {len(changes) - 8} more" if len(changes) > 8 else "")
    else:
        shown = f" (its SHA-256 does not match {POLICY_META}'s config_sha256)"
    raise RunError(
        f"{run / CONFIG} changed since the policy {policy} was trained with it{shown}; the policy acts only on the "
        "observations and actions of its own config: restore config.json from a copy of the run, or train again"
    )


def _changes_since(run: Path, recorded: str, now: dict[str, Any]) -> list[str] | None:
    """The settings of ``now`` that differ from the config of hash ``recorded``, if the checkpoint of ``run``
    records that config (its header, read for the message only); else None."""
    from safetensors import SafetensorError, safe_open

    path = run / CHECKPOINT
    if not path.is_file():
        return None
    try:
        with safe_open(str(path), framework="numpy") as f:
            meta = json.loads((f.metadata() or {}).get("usvnav") or "null")
    except (SafetensorError, OSError, ValueError):
        return None
    if not isinstance(meta, dict) or meta.get("config_sha256") != recorded or not isinstance(meta.get("config"), dict):
        return None
    if config_sha256(meta["config"]) != recorded:
        return None
    return config_changes(meta["config"], now)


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
    tensors, recorded = read_policy(path, str(path))
    if recorded is not None:  # the config on disk, even when a caller evaluates another (usvnav eval --current ...)
        check_policy_config(Path(run_dir), recorded, path)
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
    """``policy.safetensors`` (the online network, torch ``nn.Sequential`` names) + ``policy.json`` (its metadata,
    the SHA-256 of the run's config and of ``policy.safetensors``), written as one unit
    (:func:`usvnav.io.atomic_write_files`: both files or neither). The metadata, the config's hash included, is
    also in the safetensors header, where it marks the policy as one whose ``policy.json`` records both hashes."""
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
        "config_sha256": policy_config_sha256(out, cfg),  # also in the header: a policy of this format needs both
    }
    # One metadata key: safetensors stores its metadata map in arbitrary order, so several keys would make two
    # identical policies differ byte for byte.
    blob = save(
        {k: np.ascontiguousarray(v) for k, v in tensors.items()}, metadata={"usvnav": json.dumps(meta, sort_keys=True)}
    )
    atomic_write_files({out / POLICY: blob, out / POLICY_META: json_bytes({**meta, "sha256": sha256_hex(blob)})})
