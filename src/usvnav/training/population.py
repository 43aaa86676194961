"""A population of independent learners for one mission, and the member a run keeps (``TrainConfig.population``).

Which route a continuous learner settles on is close to a coin flip between homotopy classes (through a gap or
around the obstacles; docs/results/sac.md): one learner of a given seed takes the geodesic's class with
probability p, K independent learners at least once with probability 1 - (1 - p)^K. Each member is an ordinary
run directory, ``RUN/members/K``, trained in its own process from a seed derived from the run's (member 0 takes
the run's seed itself, so it is the run that ``--population 1`` would train), two processes at a time on two
cores; ``--resume`` continues the members that had not finished. The run keeps the member whose kept network
ranks first on one greedy rollout from the scenario start (:func:`rank`): solving the task, then arriving, then
fewer steps, then a larger discounted return of the MDP's own reward. Nothing in the ranking looks at the
geodesic.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from usvnav.training import checkpoint as ckpt
from usvnav.training import runs
from usvnav.training.config import TrainConfig
from usvnav.training.members import MEMBERS, member_config, member_dir
from usvnav.training.rollout import greedy_rollout

STATE = "population.json"
"""The population's own progress: training seconds of earlier processes (``--resume``)."""


class Ranked(NamedTuple):
    """A member's kept network, judged on one greedy rollout from the scenario start."""

    member: int
    seed: int
    solves: bool
    arrived: bool
    """Reached the goal collision-free (a formation possibly out of shape)."""
    steps: int
    discounted_return: float
    """The rollout's return under the run's discount, in the MDP's own reward."""

    def key(self) -> tuple[bool, bool, int, float, int]:
        """Larger ranks first: solves, arrives, fewer steps, larger return, then the lower member."""
        return (self.solves, self.arrived, -self.steps, self.discounted_return, -self.member)


def rank(run: Path, k: int) -> Ranked:
    """Member ``k``'s kept network on a greedy rollout of the run's own evaluation core."""
    d = member_dir(run, k)
    cfg = runs.load_config(d)
    core = cfg.make_core(cfg.load_grid(), 1, evaluation=True)
    agent = runs.load_policy(d, cfg)
    ro = greedy_rollout(core, agent)
    ret = float(np.sum(ro.rewards * cfg.gamma ** np.arange(ro.rewards.size)))
    arrived = ro.success and not ro.collision
    return Ranked(k, cfg.seed, bool(core.solves(ro.success, ro.path)), arrived, ro.steps, ret)


class MemberFailed(RuntimeError):
    """A member's training raised; the other members were stopped after their checkpoints. ``kind``: the name of
    the member's exception ("TrainingDiverged", ...)."""

    def __init__(self, message: str, kind: str) -> None:
        super().__init__(message)
        self.kind = kind


def _members_to_train(cfg: TrainConfig, run: Path, resume: bool) -> list[tuple[int, TrainConfig, bool]]:
    """(member, its config, whether to resume it) of every member that has not finished."""
    todo = []
    for k in range(cfg.population):
        d, mcfg = member_dir(run, k), member_config(cfg, k)
        if (d / runs.CONFIG).exists() and not (d / ckpt.FILENAME).exists():
            shutil.rmtree(d)  # stopped before its first checkpoint (e.g. killed): nothing to resume, start again
        if not (d / runs.CONFIG).exists():
            todo.append((k, mcfg, False))
        elif not ((d / runs.SUMMARY).exists() and runs.load_config(d) == mcfg):
            todo.append((k, mcfg, True))  # interrupted, or a larger --episodes budget on --resume
    if resume is False and any(r for _, _, r in todo):
        raise runs.RunError(f"{run / MEMBERS} already holds member runs; continue with --resume")
    return todo


def _first_failure(queue: Any, failure: tuple[int, str, str] | None) -> tuple[int, str, str] | None:
    """The first failure reported so far: ``failure``, else the first on the queue (which is emptied). A member
    that caught the user's Ctrl-C itself is not a failure."""
    while not queue.empty():
        msg = queue.get()
        if msg[1] != "interrupted":
            failure = failure or msg
    return failure


def train_members(
    cfg: TrainConfig,
    run: Path,
    member_main: Callable[..., None],
    train_kwargs: dict[str, Any],
    resume: bool,
    stop: Any,
    report: Callable[[str], None],
    workers: int | None = None,
) -> tuple[int, dict[int, Ranked]]:
    """Train every member that has not finished, ``workers`` processes at a time (default: the cores over the
    run's torch threads, at most the members left). ``member_main(cfg, dir, resume, queue, **train_kwargs)`` runs
    in each process (spawned: torch is never forked) and puts ``(k, kind, message)`` on the queue when it fails.
    Returns 0, or the signal that ``stop`` (a :class:`usvnav.training.loop.StopSignals`) received, after every running
    member was sent it and wrote its checkpoint; and the members that finished here, ranked."""
    todo = _members_to_train(cfg, run, resume)
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    cores = os.cpu_count() or 1
    workers = workers or max(1, min(len(todo), cores // max(cfg.torch_threads, 1)))
    running: dict[int, Any] = {}
    ranked: dict[int, Ranked] = {}
    failure: tuple[int, str, str] | None = None
    pending = list(todo)
    while pending or running:
        while pending and len(running) < workers and not stop.requested and failure is None:
            k, mcfg, again = pending.pop(0)
            member_dir(run, k).parent.mkdir(parents=True, exist_ok=True)
            p = ctx.Process(target=member_main, args=(mcfg, member_dir(run, k), again, queue, k), kwargs=train_kwargs)
            p.start()
            running[k] = p
        time.sleep(0.2)
        failure = _first_failure(queue, failure)
        for k, p in list(running.items()):
            if p.exitcode is None:
                continue
            p.join()
            del running[k]
            if p.exitcode == 0:
                r = ranked[k] = rank(run, k)
                report(
                    f"member {k} (seed {r.seed}): {'solves' if r.solves else 'arrives' if r.arrived else 'fails'}, "
                    f"{r.steps} steps, return {r.discounted_return:.3f}"
                )
            elif failure is None and not stop.requested:
                failure = (k, "exit", f"its process exited with status {p.exitcode}")
        if (stop.requested or failure is not None) and running:
            for p in running.values():
                if p.exitcode is None and p.pid is not None:
                    os.kill(p.pid, stop.requested or 15)  # each member checkpoints and exits (its StopSignals)
            for p in running.values():
                p.join()
            running.clear()
            failure = _first_failure(queue, failure)
        if stop.requested and not running:
            break
    if failure is not None:
        k, kind, message = failure
        raise MemberFailed(f"population member {k} ({member_dir(run, k)}): {message}", kind)
    return int(stop.requested), ranked


def best_member(cfg: TrainConfig, run: Path, known: dict[int, Ranked]) -> tuple[Ranked, list[Ranked]]:
    """Every member ranked (those in ``known`` already were), and the one the run keeps."""
    ranked = [known[k] if k in known else rank(run, k) for k in range(cfg.population)]
    return max(ranked, key=Ranked.key), ranked
