"""``usvnav sweep``: scenarios x settings x seeds as Ray tasks, each trial an ordinary run directory.

A sweep is the product of paper scenarios, values of settings (by name, as ``usvnav train`` flags set them) and
seeds. Each trial trains and evaluates into ``SWEEP/trials/<scenario>/<settings>/seed<S>`` exactly as
``usvnav train ... --scenario NAME --seed S`` would (the same config, so the same numbers bit for bit), through
:func:`usvnav.experiments.runner.train_or_resume`: a finished trial is skipped when the sweep runs again, a trial
whose worker died is retried by Ray and resumes from its last checkpoint. The trials run on a local Ray started
for the sweep, or on a running cluster (``address``); on a cluster ``SWEEP`` must be on a file system every node
sees. The driver writes ``SWEEP/sweep.json`` (the sweep and its trials), ``SWEEP/results.csv`` (a row per
finished trial, rewritten atomically after each) and, at the end, ``SWEEP/summary.md`` with
``SWEEP/profiles.png`` (see :func:`summarise`).

Before anything is submitted, a trial's resources (``cpus_per_trial``) are checked against the cluster: the CPUs the
local Ray will be started with (``os.cpu_count()``), or each node of the running cluster (a trial runs on one node);
a trial no node can hold is refused (:class:`SweepError`) instead of waiting forever. No Ray process outlives
:func:`sweep`: a local Ray started for the sweep is shut down on every exit, and whatever of it is still alive a few
seconds later is killed. SIGINT and SIGTERM during the trials stop them (their workers are cancelled), shut Ray down
and raise :class:`SweepInterrupted`; running the same sweep again resumes it (finished trials are kept, the others
resume from their last checkpoints).
"""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import json
import math
import os
import re
import shlex
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.experiments.scenarios import SCENARIOS, scenario_config
from usvnav.io import WriteError, atomic_write_bytes, atomic_write_json, cause, writable
from usvnav.machine import measured_on
from usvnav.stats import iqm, iqm_interval, wilson_interval
from usvnav.training import runs

SWEEP_FILE = "sweep.json"
RESULTS = "results.csv"
SUMMARY = "summary.md"
COLUMNS = (
    "scenario",
    "settings",
    "seed",
    "solved",
    "success",
    "episodes",
    "env_steps",
    "env_steps_to_solve",
    "wall_s",
    "wall_s_to_solve",
    "path_length_px",
    "min_clearance_px",
    "heading_change_sum_deg",
    "attempts",
    "run",
)


MAPPING_KEYS = ("scenarios", "seeds", "set", "episodes", "cpus_per_trial", "retries", "checkpoint_every")
"""The keys of :meth:`SweepConfig.from_mapping` (a sweep file has ``out`` and ``address`` too)."""
MAX_TRIALS = 100_000
"""The most trials a sweep may have (more is a typo: ``--seeds 0-9999999999``, or a grid of too many values)."""


class SweepError(ValueError):
    """A sweep that cannot start: bad specification, no Ray, a folder holding another sweep, a trial larger than
    the cluster's nodes."""


class TrialFailed(SweepError):
    """A trial that raised inside its Ray task (``cause``: the exception's type and first line), or whose worker
    died more often than Ray's retries allow: one line naming the trial, its run directory and the cause, how many
    trials finished and the command that resumes the sweep (once the cause is fixed). The trials still running were
    stopped; they resume from their last checkpoints."""

    def __init__(self, trial: Trial, run: Path, cause: str, finished: int, total: int, resume: str) -> None:
        super().__init__(
            f"sweep trial {trial.scenario} {trial.label} seed {trial.seed} failed (run directory {run}): {cause}; "
            f"{finished} of {total} trials finished, the others resume from their last checkpoints; once the cause is "
            f"fixed, resume with: {resume}"
        )
        self.trial, self.run, self.cause, self.finished, self.total, self.resume = (
            trial, run, cause, finished, total, resume
        )  # fmt: skip


class SweepInterrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM stopped a sweep: its trials were stopped and Ray shut down; the same sweep run again
    resumes it. ``exit_code`` is the shell's 128 + the signal's number (130, 143)."""

    def __init__(self, signum: int, finished: int, total: int) -> None:
        super().__init__(signum, finished, total)
        self.signum, self.finished, self.total = signum, finished, total
        self.signal_name = signal.Signals(signum).name
        self.exit_code = 128 + signum


@dataclass(frozen=True)
class SweepConfig:
    """What a sweep runs: every scenario x every combination of ``grid`` values x every seed."""

    scenarios: tuple[str, ...] = ("fig10a", "fig10b", "fig10c", "fig10d")
    seeds: tuple[int, ...] = tuple(range(10))
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    """Settings by name and the values each takes (the product is swept)."""
    episodes: int | None = None
    """Episode budget of every trial (None: the scenario's own default)."""
    budgets: tuple[tuple[str, int], ...] = ()
    """Episode budgets of particular scenarios, over ``episodes`` (as ``usvnav reproduce --full`` gives them)."""
    cpus_per_trial: int = 1
    retries: int = 3
    """Times Ray reruns a trial whose worker died (each resumes from the trial's checkpoint)."""
    checkpoint_every_s: float = 60.0
    """Checkpoint interval of every trial (what a retried trial loses at most)."""

    def __post_init__(self) -> None:
        if not self.scenarios or not self.seeds:
            raise SweepError("a sweep needs at least one scenario and one seed")
        unknown = [s for s in self.scenarios if s not in SCENARIOS]
        if unknown:
            raise SweepError(f"unknown scenario(s) {', '.join(unknown)}; known: {', '.join(SCENARIOS)}")
        if self.cpus_per_trial < 1 or self.retries < 0 or not self.checkpoint_every_s > 0:
            raise SweepError("--cpus-per-trial must be at least 1, --retries at least 0, checkpoints every > 0 s")
        for key, values in self.grid:
            labels = [str(v) for v in values]
            twice = next((v for v in labels if labels.count(v) > 1), None)
            if twice is not None:  # two trials of one run directory
                raise SweepError(f"--set {key.replace('_', '-')}: the value {twice} is given twice")
        n = len(self.scenarios) * len(self.seeds) * math.prod(len(values) for _, values in self.grid)
        if n > MAX_TRIALS:
            raise SweepError(f"a sweep of {n:,} trials (scenarios x settings x seeds); at most {MAX_TRIALS:,}")

    @classmethod
    def from_mapping(cls, spec: dict[str, Any], where: str = "sweep") -> SweepConfig:
        """A sweep from plain values, as a TOML sweep file or the command line gives them: ``scenarios`` (list or
        comma-separated), ``seeds`` (list, or text as :func:`parse_seeds` reads), ``set`` (setting -> list of
        values), ``episodes``, ``cpus_per_trial``, ``retries``, ``checkpoint_every``; the rest default."""
        known = set(MAPPING_KEYS)
        unknown = sorted(set(spec) - known)
        if unknown:
            raise SweepError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        kw: dict[str, Any] = {}
        if "scenarios" in spec:
            sc = spec["scenarios"]
            if not isinstance(sc, str) and not (isinstance(sc, list) and all(isinstance(v, str) for v in sc)):
                raise SweepError(f"{where}: scenarios must be a list of scenario names or text such as fig10a,fig10c")
            kw["scenarios"] = tuple(v.strip() for v in (sc.split(",") if isinstance(sc, str) else sc) if v.strip())
        if "seeds" in spec:
            seeds = spec["seeds"]
            if isinstance(seeds, str):
                kw["seeds"] = parse_seeds(seeds)
            elif isinstance(seeds, list) and all(isinstance(v, int) and v >= 0 for v in seeds):
                kw["seeds"] = tuple(dict.fromkeys(seeds))
            else:
                raise SweepError(f"{where}: seeds must be non-negative integers or text such as 0-9")
        if "set" in spec:
            grid = spec["set"]
            if not isinstance(grid, dict) or not all(isinstance(v, list) and v for v in grid.values()):
                raise SweepError(f"{where}: set must map each setting to a list of values")
            nested = [k for k, v in grid.items() if any(isinstance(x, list | dict) for x in v)]
            if nested:
                raise SweepError(f"{where}: set.{nested[0]}: each value must be a number, true/false or text")
            kw["grid"] = tuple((k.replace("-", "_"), tuple(v)) for k, v in grid.items())
        for key, name in (("episodes", "episodes"), ("cpus_per_trial", "cpus_per_trial"), ("retries", "retries")):
            if key in spec:
                if isinstance(spec[key], bool) or not isinstance(spec[key], int):
                    raise SweepError(f"{where}: {key} must be an integer")
                kw[name] = spec[key]
        if "checkpoint_every" in spec:
            every = spec["checkpoint_every"]
            if isinstance(every, bool) or not isinstance(every, int | float) or not math.isfinite(every):
                raise SweepError(f"{where}: checkpoint_every must be a number of seconds")
            kw["checkpoint_every_s"] = float(every)
        return cls(**kw)

    def trials(self) -> list[Trial]:
        names = [k for k, _ in self.grid]
        combos = list(itertools.product(*(values for _, values in self.grid)))
        budget = dict(self.budgets)
        return [
            Trial(sc, tuple(zip(names, combo)), seed, budget.get(sc, self.episodes))
            for sc in self.scenarios
            for combo in combos
            for seed in self.seeds
        ]


@dataclass(frozen=True)
class Trial:
    scenario: str
    settings: tuple[tuple[str, Any], ...]
    seed: int
    episodes: int | None = None

    @property
    def label(self) -> str:
        """The settings as ``k=v;k=v`` (``default`` when none)."""
        return ";".join(f"{k}={v}" for k, v in self.settings) or "default"

    @property
    def path(self) -> Path:
        """Where the trial's run directory is, under ``SWEEP/trials``."""
        return Path(self.scenario) / self.label.replace(";", ",").replace("/", "_") / f"seed{self.seed}"

    def config(self) -> Any:
        """The config ``usvnav train --scenario ... --seed ...`` with these settings would train."""
        settings: dict[str, Any] = dict(self.settings)
        if self.episodes is not None:
            settings["episodes"] = self.episodes
        return scenario_config(self.scenario, None, seed=self.seed, **settings)


def read_sweep_file(path: Path) -> dict[str, Any]:
    """A TOML sweep file: the keys of :meth:`SweepConfig.from_mapping`, plus ``out`` and ``address``."""
    import tomllib

    try:
        return tomllib.loads(path.read_text())
    except OSError as exc:
        raise SweepError(f"--config {path}: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SweepError(f"--config {path}: not TOML ({exc})") from None


def parse_seeds(text: str) -> tuple[int, ...]:
    """``0-9``, ``0,3,7`` or ``0-2,10`` -> the seeds, in order, each once."""
    out: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            seeds = range(int(lo), int(hi or lo) + 1)
            if len(out) + len(seeds) > MAX_TRIALS:
                raise SweepError(f"--seeds {text!r}: more than {MAX_TRIALS:,} seeds")
            out += seeds
    except ValueError as exc:
        if isinstance(exc, SweepError):
            raise
        raise SweepError(f"--seeds {text!r}: give seeds as 0-9, 0,3,7 or 0-2,10") from None
    if not out or min(out) < 0:
        raise SweepError(f"--seeds {text!r}: give seeds as 0-9, 0,3,7 or 0-2,10 (non-negative)")
    return tuple(dict.fromkeys(out))


def parse_set(text: str) -> tuple[str, tuple[Any, ...]]:
    """``KEY=V1,V2`` -> the setting and its values (numbers, true/false, or text)."""
    key, sep, values = text.partition("=")
    if not sep or not key.strip() or not values.strip():
        raise SweepError(f"--set {text!r}: give KEY=VALUE[,VALUE...]")

    def value(v: str) -> Any:
        v = v.strip()
        if v.lower() in ("true", "false"):
            return v.lower() == "true"
        for kind in (int, float):
            try:
                return kind(v)
            except ValueError:
                pass
        return v

    return key.strip().replace("-", "_"), tuple(value(v) for v in values.split(","))


def merge_settings(from_file: dict[str, Any], flags: list[str]) -> dict[str, list[Any]]:
    """A sweep file's ``[set]`` table with ``--set KEY=V1,V2`` flags over it, keys spelled one way (``n-step`` and
    ``n_step`` are one setting: the flag's values replace the file's)."""
    merged = {str(k).replace("-", "_"): v for k, v in from_file.items()}
    return {**merged, **{k: list(v) for k, v in map(parse_set, flags)}}


def resume_command(config: SweepConfig, out: Path, address: str | None = None) -> str:
    """A ``usvnav sweep`` command of exactly ``config`` into ``out`` (what finished is kept, the rest resumes): the
    flags that give the same :class:`SweepConfig`, so the same ``sweep.json``. A sweep with ``budgets`` (``usvnav
    reproduce --seeds``) has no such flags: its caller gives its own command."""
    words = ["usvnav", "sweep", "--out", str(out), "--scenarios", ",".join(config.scenarios)]
    words += ["--seeds", _seeds_text(config.seeds)]
    for key, values in config.grid:
        words += ["--set", f"{key.replace('_', '-')}={','.join(map(_value_text, values))}"]
    defaults = SweepConfig()
    if config.episodes is not None:
        words += ["--episodes", str(config.episodes)]
    if config.cpus_per_trial != defaults.cpus_per_trial:
        words += ["--cpus-per-trial", str(config.cpus_per_trial)]
    if config.retries != defaults.retries:
        words += ["--retries", str(config.retries)]
    if config.checkpoint_every_s != defaults.checkpoint_every_s:
        words += ["--checkpoint-every", repr(config.checkpoint_every_s)]
    if address:
        words += ["--address", address]
    return shlex.join(words)


def _seeds_text(seeds: tuple[int, ...]) -> str:
    """Seeds as :func:`parse_seeds` reads them back, runs of consecutive seeds as ``lo-hi``: ``0-9,20``."""
    parts, i = [], 0
    while i < len(seeds):
        j = i
        while j + 1 < len(seeds) and seeds[j + 1] == seeds[j] + 1:
            j += 1
        parts.append(str(seeds[i]) if i == j else f"{seeds[i]}-{seeds[j]}")
        i = j + 1
    return ",".join(parts)


def _value_text(v: Any) -> str:
    """A setting's value as :func:`parse_set` reads it back (true/false, a number's shortest exact form, text)."""
    if isinstance(v, bool):
        return str(v).lower()
    return repr(v) if isinstance(v, float) else str(v)


_ANSI = re.compile(r"\x1b\[[0-?]*[ -/]*[@-~]|\x1b[@-_]")
"""An ANSI escape sequence (Ray colours its messages): never shown to the user."""


def _first_line(text: str) -> str:
    """The first line of ``text`` that holds anything, without escape sequences or control characters."""
    for line in _ANSI.sub("", text).splitlines():
        line = "".join(c for c in line if c.isprintable()).strip()
        if line:
            return line
    return ""


def failure_cause(err: BaseException, retries: int = 0) -> str:
    """Why a trial failed, in one line. A RayTaskError (the trial raised): the exception's own first line, its
    type named unless it is a user error (a ValueError, a WriteError, an OSError as the CLI prints it). Another
    RayError (its worker died with no retries left, its node died, ...): Ray's first line."""
    import ray.exceptions

    if isinstance(err, ray.exceptions.RayTaskError):
        raised = err.cause
        if not isinstance(raised, BaseException):  # pragma: no cover - Ray always sets one
            last = [ln for ln in _ANSI.sub("", err.traceback_str or "").splitlines() if ln.strip()]
            return _first_line(last[-1] if last else "") or "the trial raised an exception"
        if isinstance(raised, ray.exceptions.RayTaskError):  # a task of the task
            return failure_cause(raised, retries)
        if isinstance(raised, OSError) and not isinstance(raised, WriteError):
            return f"{raised.filename}: {cause(raised)}" if raised.filename else cause(raised)
        text = _first_line(str(raised))
        if isinstance(raised, ValueError | WriteError):
            return text or type(raised).__name__
        return f"{type(raised).__name__}: {text}" if text else type(raised).__name__
    text = _first_line(str(err)) or type(err).__name__
    if isinstance(err, ray.exceptions.WorkerCrashedError):
        return f"its worker died and Ray's retries (--retries {retries}) are used up: {text}"
    return text


def run_trial(trial: Trial, root: str, threads: int = 1, checkpoint_every_s: float = 60.0) -> dict[str, Any]:
    """Train (or resume, or reuse) one trial into its run directory and return its results row."""
    from usvnav.experiments.runner import train_or_resume

    _set_threads(threads)
    run = Path(root) / "trials" / trial.path
    count = _attempts_file(run)  # its folder made by the writer (a WriteError, one line, if it cannot be)
    atomic_write_bytes(count, f"{_attempts(run) + 1}\n{os.getpid()}\n".encode())  # and which process runs it
    what = f"sweep trial {trial.scenario} {trial.label} seed {trial.seed}"
    result = train_or_resume(trial.config(), run, checkpoint_every_s=checkpoint_every_s, what=what, asker="the sweep")
    return result_row(trial, run, result)


def _attempts_file(run: Path) -> Path:
    """Beside the run directory (a run directory holds only the run's own files)."""
    return run.with_name(run.name + ".attempts")


def _attempts(run: Path) -> int:
    """How many times a worker started the trial (more than 1: Ray reran it after its worker died)."""
    f = _attempts_file(run)
    return int(f.read_text().split()[0]) if f.is_file() else 0


def trial_pid(run: Path) -> int | None:
    """The process id of the worker that last started the trial (None before one has)."""
    f = _attempts_file(run)
    return int(f.read_text().split()[1]) if f.is_file() else None


def _set_threads(threads: int) -> None:
    import numba
    import torch

    torch.set_num_threads(threads)
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]


def result_row(trial: Trial, run: Path, result: dict[str, Any]) -> dict[str, Any]:
    summary = json.loads((run / runs.SUMMARY).read_text())
    solve_wall = next((e["wall_s"] for e in summary["evals"] if e.get("solves")), None)
    m = result.get("metrics", {})
    return {
        "scenario": trial.scenario,
        "settings": trial.label,
        "seed": trial.seed,
        "solved": bool(summary["solved"]),
        "success": bool(m.get("solved", result.get("success"))),
        "episodes": summary["episodes"],
        "env_steps": summary["env_steps"],
        "env_steps_to_solve": summary["first_solved_env_steps"],
        "wall_s": summary["wall_s"],
        "wall_s_to_solve": solve_wall,
        "path_length_px": m.get("path_length_px"),
        "min_clearance_px": m.get("min_clearance_px"),
        "heading_change_sum_deg": m.get("heading_change_sum_deg"),
        "attempts": _attempts(run),
        "run": str(Path("trials") / trial.path),
    }


def sweep(
    config: SweepConfig,
    out: Path,
    address: str | None = None,
    progress: bool = True,
    log: Callable[[str], None] = print,
    resume: str | None = None,
) -> list[dict[str, Any]]:
    """Run every trial of ``config`` not finished yet on Ray; returns all rows (``out/results.csv``).

    Raises :class:`SweepError` before anything runs for a sweep that cannot (a trial no node of the cluster can
    hold, a trial whose run directory holds a run of other settings, say), :class:`TrialFailed` when a trial
    failed (the others were stopped; ``resume``: the command its message gives, by default
    :func:`resume_command`), and :class:`SweepInterrupted` when SIGINT or SIGTERM stopped it (see the module
    docstring)."""
    try:
        import ray
    except ImportError:
        raise SweepError("usvnav sweep needs Ray: pip install 'usvnav[sweep]'") from None
    trials = config.trials()
    configs = {}
    for t in trials:  # every config must resolve before anything runs
        try:
            configs[t] = t.config()
        except ValueError as exc:
            raise SweepError(f"{t.scenario} with {t.label}: {exc}") from None
    claim(out, config, write=False)
    from usvnav.experiments.runner import RunConfigDiffers, check_run_config, has_checkpoint, is_finished

    rows: dict[Trial, dict[str, Any]] = {}
    todo = []
    for t in trials:  # a finished trial's row is read off its run directory, the record of what it did
        run = out / "trials" / t.path
        if is_finished(run) or has_checkpoint(run):  # kept: it must be a run of the settings the sweep asks for
            try:
                check_run_config(configs[t], run, f"sweep trial {t.scenario} {t.label} seed {t.seed}", "the sweep")
            except RunConfigDiffers as exc:
                raise SweepError(str(exc)) from None
        if is_finished(run):
            rows[t] = result_row(t, run, json.loads((run / runs.EVAL).read_text()))
        else:
            todo.append(t)
    started = bool(todo) and not ray.is_initialized()
    if started and address is None:  # before Ray starts: what the local Ray will have
        check_resources(config, [{"CPU": float(os.cpu_count() or 1)}], "the local Ray cluster")
    log(f"sweep: {len(trials)} trials, {len(trials) - len(todo)} finished earlier, {len(todo)} to run")
    if todo:
        again = resume or (resume_command(config, out, address) if not config.budgets else "the same command")
        _run_on_ray(ray, config, out, trials, todo, rows, address, started, progress, log, again)
    else:
        claim(out, config)
    ordered = _ordered(rows, trials)
    write_results(out, ordered)
    summarise(ordered, out)
    return ordered


def _run_on_ray(
    ray: Any,
    config: SweepConfig,
    out: Path,
    trials: list[Trial],
    todo: list[Trial],
    rows: dict[Trial, dict[str, Any]],
    address: str | None,
    started: bool,
    progress: bool,
    log: Callable[[str], None],
    resume: str,
) -> None:
    """The trials of ``todo`` on Ray: a local Ray started (``started``, ``address`` None) or the cluster at
    ``address`` joined, its resources checked, the trials run under :class:`_StopOnSignals`, and whatever this
    started shut down on every way out (a local Ray also watched by :class:`_Reaper`)."""
    stop = _StopOnSignals()
    try:
        with stop, _Reaper(started and address is None) as reaper:
            since = time.time()
            try:
                if started:
                    _init_ray(ray, address, log)
                    stop.install()  # over any handler ray.init installed
                    stop.check()  # a signal that came while Ray started
                if not started or address is not None:
                    where = f"the Ray cluster at {address}" if address else "the running Ray cluster"
                    check_resources(config, _node_resources(ray), where)
                claim(out, config)
                _run_trials(ray, config, out, trials, todo, rows, progress, log, stop.check, resume)
            finally:
                stop.defer()  # a signal from here on waits for the clean-up
                if started:
                    _shutdown(ray, since if address is None else None, reaper.pid)
                reaper.done()
    except BaseException as exc:
        signum = exc.signum if isinstance(exc, _Signalled) else stop.signum
        if signum is None:
            raise
        raise SweepInterrupted(signum, len(rows), len(trials)) from None


def check_resources(config: SweepConfig, nodes: list[dict[str, float]], where: str) -> None:
    """Refuse a trial that asks more of a resource than the cluster has, or than its largest node has (a trial
    runs on one node): Ray would wait for it forever. ``nodes``: each node's resources, Ray's names (``CPU``)."""
    asked = {"CPU": ("--cpus-per-trial", config.cpus_per_trial, "CPU")}
    for name, (flag, amount, unit) in asked.items():
        have = [float(n.get(name, 0.0)) for n in nodes]
        total, largest = sum(have), max(have, default=0.0)
        if amount > total:
            raise SweepError(f"{flag} {amount:g} asks more than the {_count(total, unit)} of {where}")
        if amount > largest:
            raise SweepError(
                f"{flag} {amount:g} asks more than the {_count(largest, unit)} of the largest node of {where} "
                f"({_count(total, unit)} over {len(have)} nodes; a trial runs on one node)"
            )


def _count(n: float, unit: str) -> str:
    return f"{n:g} {unit}" + ("" if n == 1 else "s")


def _node_resources(ray: Any) -> list[dict[str, float]]:
    """The resources of each live node of the cluster Ray is connected to."""
    nodes = [dict(n.get("Resources", {})) for n in ray.nodes() if n.get("Alive", n.get("alive", True))]
    return nodes or [dict(ray.cluster_resources())]


class _Signalled(BaseException):
    """Raised in the main thread by :class:`_StopOnSignals` (a BaseException: no ``except Exception`` eats it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


class _StopOnSignals:
    """SIGINT and SIGTERM stop a sweep by an exception in the main thread, :class:`_Signalled`, raised where it is
    safe: the handler records the signal and :meth:`check` raises it, called between Ray's calls (an exception
    raised inside one, from Ray's own signal check, leaves the core worker broken: a SystemError, or a crash at
    exit). A second signal before that raises at once (Ray hangs, say, connecting to a cluster). After
    :meth:`defer` (the clean-up) signals are only recorded, and raised once the block ends if nothing else is. The
    first signal is :attr:`signum`; the previous handlers come back at the end. Off the main thread (no signal
    handlers there) this does nothing."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self._active = threading.current_thread() is threading.main_thread()
        self._previous: dict[int, Any] = {}
        self._deferred = False
        self._raised = False
        self.signum: int | None = None

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is None:
            self.signum = signum
        elif not self._deferred and not self._raised:
            self._raised = True
            raise _Signalled(self.signum)

    def install(self) -> None:
        if self._active:
            for s in self.SIGNALS:
                signal.signal(s, self._handler)

    def check(self) -> None:
        """Raise :class:`_Signalled` if a signal came (and the clean-up has not begun)."""
        if self.signum is not None and not self._deferred and not self._raised:
            self._raised = True
            raise _Signalled(self.signum)

    def defer(self) -> None:
        self._deferred = True

    def __enter__(self) -> _StopOnSignals:
        if self._active:
            self._previous = {s: signal.getsignal(s) for s in self.SIGNALS}
            self.install()
        return self

    def __exit__(self, kind: Any, exc: Any, tb: Any) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        if self.signum is not None and kind is None:
            raise _Signalled(self.signum)  # it came during the clean-up of a sweep that ended


REAPER = r"""
import os, select, signal, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C reaches the whole process group: the driver handles it
signal.signal(signal.SIGTERM, signal.SIG_IGN)
parent, me = int(sys.argv[1]), os.getpid()
def stat(pid):
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return fields[0], int(fields[1]), fields[19]  # state, parent, start time
start = stat(me)[2]
seen = {}
while True:
    kids = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                state, ppid, started = stat(int(name))
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append((int(name), started))
    todo = [parent]
    while todo:
        for pid, started in kids.get(todo.pop(), []):
            if pid != me and int(started) >= int(start) and pid not in seen:
                seen[pid] = started
                todo.append(pid)
            elif pid in seen:
                todo.append(pid)
    ready, _, _ = select.select([0], [], [], 0.5)
    if ready:
        data = os.read(0, 64)
        if data:
            sys.exit(0)  # the driver shut its Ray down itself
        break  # the driver is gone without: kill what it started
for pid, started in seen.items():
    try:
        if stat(pid)[2] == started:
            os.kill(pid, signal.SIGKILL)
    except (OSError, IndexError, ValueError):
        pass
"""
"""The watchdog of a local Ray: records the driver's descendants started after it (every 0.5 s) and, if the driver
dies without saying it shut Ray down (SIGKILL, a crash), kills them."""


class _Reaper:
    """:data:`REAPER` in a process of its own while a local Ray runs (Linux, where ``/proc`` is): no Ray process
    outlives even a driver killed with SIGKILL (Ray's raylet dies with its parent, its agents do not)."""

    def __init__(self, enabled: bool) -> None:
        self._enabled = enabled and os.path.isdir("/proc/self")
        self._proc: Any = None

    def __enter__(self) -> _Reaper:
        if self._enabled:
            import subprocess

            with contextlib.suppress(OSError):
                self._proc = subprocess.Popen(
                    [sys.executable, "-c", REAPER, str(os.getpid())],
                    stdin=subprocess.PIPE,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    start_new_session=True,
                )
        return self

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def done(self) -> None:
        """Ray is shut down: the watchdog ends without killing anything."""
        if self._proc is not None and self._proc.stdin is not None and not self._proc.stdin.closed:
            with contextlib.suppress(OSError):
                self._proc.stdin.write(b"done\n")
                self._proc.stdin.close()

    def __exit__(self, *exc: object) -> None:
        if self._proc is not None:
            self.done()
            try:
                self._proc.wait(timeout=5)
            except Exception:
                self._proc.kill()
                self._proc.wait()


def _shutdown(ray: Any, since: float | None, keep: int | None = None) -> None:
    """``ray.shutdown()``; with ``since`` (a local Ray this process started then), every process this process
    started from then on (but ``keep``) that is still alive 5 s later is killed, and waited for (2 s more at
    most)."""
    procs = [p for p in _children_since(since) if p.pid != keep] if since is not None else []
    try:
        ray.shutdown()
    finally:
        alive = _wait_gone(procs, 5.0)
        for p in alive:
            with contextlib.suppress(Exception):
                p.kill()
        _wait_gone(alive, 2.0)


def _wait_gone(procs: list[Any], timeout: float) -> list[Any]:
    """The processes of ``procs`` still alive after waiting up to ``timeout`` s for them to end (a zombie has)."""
    deadline = time.monotonic() + timeout
    while True:
        alive = [p for p in procs if _alive(p)]
        if not alive or time.monotonic() >= deadline:
            return alive
        time.sleep(0.05)


def _alive(p: Any) -> bool:
    import psutil

    try:
        return bool(p.is_running()) and p.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


def _children_since(since: float) -> list[Any]:
    """This process's descendants started at ``since`` or later (the local Ray's raylet, GCS, agents, workers)."""
    try:
        import psutil  # Ray ships it
    except ImportError:
        return []
    out = []
    with contextlib.suppress(psutil.Error):
        for p in psutil.Process().children(recursive=True):
            with contextlib.suppress(psutil.Error):
                if p.create_time() >= since - 1.0:
                    out.append(p)
    return out


def _init_ray(ray: Any, address: str | None, log: Callable[[str], None]) -> None:
    """A local Ray of this machine's CPUs without a dashboard (``address`` None), or the cluster at ``address``.
    Ray's own SIGTERM handlers (``sys.exit`` wherever the signal lands) are kept out while it starts, so that the
    sweep's stay; where they cannot be, a SIGTERM while Ray starts is a signal like any other all the same."""
    try:
        with _without_ray_sigterm_handlers():
            context = ray.init(
                address=address,
                num_cpus=None if address else os.cpu_count(),
                include_dashboard=False if address is None else None,
                log_to_driver=False,
                configure_logging=False,
            )
    except SystemExit as exc:
        if exc.code == signal.SIGTERM:
            raise _Signalled(signal.SIGTERM) from None
        raise
    if getattr(context, "dashboard_url", None):  # a cluster's own dashboard
        log(f"sweep: Ray dashboard at http://{context.dashboard_url}")


@contextlib.contextmanager
def _without_ray_sigterm_handlers() -> Iterator[None]:
    """``ray._private.utils.set_sigterm_handler`` (how ``ray.init`` and a head node it starts install theirs) made
    a no-op for the block; nothing if this Ray has no such function (its handlers then stay: see
    :func:`_init_ray`)."""
    try:
        from ray._private import utils as ray_utils

        original = ray_utils.set_sigterm_handler
    except (ImportError, AttributeError):
        original = None
    if original is None:
        yield
        return
    ray_utils.set_sigterm_handler = lambda handler: None
    try:
        yield
    finally:
        ray_utils.set_sigterm_handler = original


def _run_trials(
    ray: Any,
    config: SweepConfig,
    out: Path,
    trials: list[Trial],
    todo: list[Trial],
    rows: dict[Trial, dict[str, Any]],
    progress: bool,
    log: Callable[[str], None] = print,
    check: Callable[[], None] = lambda: None,
    resume: str = "the same command",
) -> None:
    """Every trial of ``todo`` as a Ray task; ``rows`` and ``out/results.csv`` gain each row as it finishes. A
    trial that fails (it raised, or its worker died more often than ``config.retries``) is :class:`TrialFailed`
    (``resume``: the command it names). On any exception (a signal's too) the trials still running are
    cancelled, their workers killed. ``check`` is called after every wait (it raises to stop the sweep)."""
    task = ray.remote(num_cpus=config.cpus_per_trial, max_retries=config.retries)(run_trial)
    args = (str(out), config.cpus_per_trial, config.checkpoint_every_s)
    pending: dict[Any, Trial] = {}
    try:
        for t in todo:
            pending[task.remote(t, *args)] = t
            check()
        log(f"sweep: {len(todo)} trial(s) submitted, {config.cpus_per_trial} CPU(s) each")
        with _Progress(len(todo), progress) as bar:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
                check()
                if not done:
                    bar.show_running([(t, out / "trials" / t.path) for t in pending.values()])
                    continue
                t = pending.pop(done[0])
                try:
                    row = ray.get(done[0])
                except ray.exceptions.RayError as err:
                    run = out / "trials" / t.path
                    raise TrialFailed(t, run, failure_cause(err, config.retries), len(rows), len(trials),
                                      resume) from err  # fmt: skip
                rows[t] = row
                write_results(out, _ordered(rows, trials))
                bar.advance(t, f"{t.scenario} {t.label} seed {t.seed}: {'solved' if row['solved'] else 'not solved'}")
    except BaseException:
        for ref in pending:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        raise


def claim(out: Path, config: SweepConfig, write: bool = True) -> None:
    """Write ``sweep.json`` (with ``write`` False only check that it could be); a folder that holds another sweep
    (or other files), or a file, is refused."""
    spec = {"format": "usvnav-sweep-1", "config": asdict(config)}
    spec_json = json.loads(json.dumps(spec))
    path = out / SWEEP_FILE
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} is a file, not a folder; choose an empty or new folder")
    if path.is_file():
        try:
            same = json.loads(path.read_text()) == spec_json
        except (OSError, ValueError):
            same = False
        if not same:
            raise SweepError(f"{out} holds another sweep ({path}); choose another --out")
        return
    if out.exists() and any(out.iterdir()):
        raise SweepError(f"--out {out} holds other files; choose an empty or new folder")
    if not write:
        writable(path, "the sweep file")
        return
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, spec_json, indent=1)


def _ordered(rows: dict[Trial, dict[str, Any]], trials: list[Trial]) -> list[dict[str, Any]]:
    return [rows[t] for t in trials if t in rows]


def write_results(out: Path, rows: Iterable[dict[str, Any]]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r[k]) for k in COLUMNS})
    atomic_write_bytes(out / RESULTS, buf.getvalue().encode())


@dataclass
class _Progress:
    """An overall bar, a line per finished trial, and a live line per running trial (read off its metrics)."""

    total: int
    enabled: bool
    _progress: Any = field(default=None, init=False)
    _running: dict[Trial, Any] = field(default_factory=dict, init=False)

    def __enter__(self) -> _Progress:
        if self.enabled:
            from rich.progress import Progress

            self._progress = Progress(transient=False)
            self._progress.start()
            self._task = self._progress.add_task("sweep", total=self.total)
        return self

    def show_running(self, trials: list[tuple[Trial, Path]]) -> None:
        if self._progress is None:
            return
        for t, run in trials:
            line = running_line(t, run)
            if line is None:
                continue
            if t not in self._running:
                self._running[t] = self._progress.add_task(line, total=None)
            self._progress.update(self._running[t], description=line)

    def advance(self, trial: Trial, line: str) -> None:
        """``trial`` finished: its live line gives way to ``line``."""
        if self._progress is not None:
            self._progress.console.print(line)
            self._progress.advance(self._task)
            if trial in self._running:
                self._progress.remove_task(self._running.pop(trial))

    def __exit__(self, *exc: object) -> None:
        if self._progress is not None:
            self._progress.stop()


def running_line(trial: Trial, run: Path) -> str | None:
    """``scenario settings seed S: N episodes, success P%`` (over the last 100 rows of its metrics), or None
    before the trial has written any. The file is read while the trial appends to it: only whole rows count (a
    row cut short by the read would have raised and stopped the sweep)."""
    try:
        with (run / runs.METRICS).open("rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 8192))
            chunk = f.read().decode(errors="replace")
    except OSError:
        return None
    # the first line may start mid-row, the last end mid-row (not yet terminated)
    tail = chunk.split("\n")[1:-1]
    rows = [r.split(",") for r in tail if r[:1].isdigit()]
    rows = [r for r in rows if len(r) == len(runs.METRICS_COLUMNS)][-100:]
    if not rows:
        return None
    success = np.mean([r[3] == "1" for r in rows])
    return f"  {trial.scenario} {trial.label} seed {trial.seed}: {int(rows[-1][0]):,} episodes, success {success:.0%}"


def summarise(rows: list[dict[str, Any]], out: Path) -> Path:
    """``summary.md`` and ``profiles.png``: per scenario and settings, over seeds, the share solved and the
    greedy success with Wilson 95% intervals, and the IQM of env steps and wall time to solve (over the seeds
    that solved) with percentile-bootstrap 95% intervals; performance profiles of env steps to solve."""
    from usvnav.evaluation.plots import plot_performance_profiles

    def flag(v: Any) -> bool:
        return v is True or str(v).lower() == "true"

    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["settings"]), []).append(r)
    lines = [
        "# usvnav sweep",
        "",
        "Per scenario and settings, over seeds. Solved: training met the scenario's solve rule; arrived: the greedy "
        "rollout of the final policy solves the task. Intervals: Wilson 95% for shares, percentile bootstrap 95% "
        "(scipy.stats.bootstrap, 4,000 resamples) for the interquartile mean (IQM) over the seeds that solved.",
        "",
        measured_on(),
        "",
        "| scenario | settings | seeds | solved | arrived | IQM env steps to solve | IQM wall s to solve |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    profiles: dict[str, np.ndarray] = {}
    for (sc, label), rs in groups.items():
        n = len(rs)
        solved = [flag(r["solved"]) for r in rs]
        arrived = [flag(r["success"]) for r in rs]
        cells = []
        for hits in (solved, arrived):
            low, high = wilson_interval(sum(hits), n)
            cells.append(f"{sum(hits)}/{n} ({low:.0%}-{high:.0%})")
        for key, fmt in (("env_steps_to_solve", ",.0f"), ("wall_s_to_solve", ".2f")):
            x = np.array([float(r[key]) for r in rs if r[key] not in (None, "")])
            if x.size:
                low, high = iqm_interval(x)
                cells.append(f"{iqm(x):{fmt}} ({low:{fmt}}-{high:{fmt}})")
            else:
                cells.append("-")
        lines.append(f"| {sc} | {label} | {n} | " + " | ".join(cells) + " |")
        steps = np.array([float(r["env_steps_to_solve"]) if flag(r["solved"]) else np.inf for r in rs])
        profiles[f"{sc} {label}" if label != "default" else sc] = steps
    path = out / SUMMARY
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())
    plot_performance_profiles(profiles, out / "profiles.png")
    return path
