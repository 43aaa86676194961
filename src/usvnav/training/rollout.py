"""Greedy rollouts: one episode of a trained policy from the scenario start, on a one-env core."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple, TypeVar

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.core import BatchedCore, StepBatch
from usvnav.learners.base import Actor

F = TypeVar("F", bound=Callable[..., Any])


def one_blas_thread(fn: F) -> F:
    """Run ``fn`` with numpy's BLAS on one thread: a policy's products in a rollout are small (tens of rows), and
    on more threads OpenBLAS's workers spin between them against the ray caster's threads (measured in
    docs/measurements/generalist.md, "Decision time")."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def apply_actions(core: BatchedCore, agent: Any, actions: NDArray[Any]) -> StepBatch:
    """Step ``core`` by an agent's batched actions: indices of a discrete learner, or the (N, action_dim) vectors of
    a continuous one (``agent.continuous``)."""
    if agent.continuous:
        return core.step_continuous(actions)
    return core.step(actions)


class Rollout(NamedTuple):
    """A greedy episode from the scenario start."""

    success: bool
    collision: bool
    steps: int
    path: NDArray[np.float64]
    """(steps + 1, vessels, 3) poses ``(x, y, phi)``, start first."""
    actions: NDArray[Any]
    """(steps,) action indices taken, or (steps, action_dim) continuous actions."""
    rewards: NDArray[np.float64]
    """(steps,) the reward of each step (a formation's: the sum over its vessels)."""
    track: NDArray[np.float64] | None = None
    """(K, 2) the ground track sailed, every integrator segment of every step (a core with a vessel model or a
    current, whose steps are not straight), start first; None: the straight steps of ``path``."""


@one_blas_thread
def greedy_rollout(core: BatchedCore, agent: Actor) -> Rollout:
    """Greedy episode from the scenario start on a 1-env core (no auto-reset), among the allowed actions."""
    core.reset_envs(np.arange(1), start=core.scenario.start)
    path, actions, rewards = [core.poses(0)], [], []
    track: list[NDArray[np.float64]] = [core.poses(0)[:1, :2]]
    out = None
    for _ in range(core.config.max_steps):
        a = agent.greedy(core.observe(), core.mask if core.shielded else None)
        out = apply_actions(core, agent, a)
        path.append(core.poses(0))
        sailed = core.last_track
        if sailed is not None:
            track.append(np.stack([sailed[0][1:, 0], sailed[1][1:, 0]], axis=-1))
        actions.append(a[0])
        rewards.append(float(np.sum(out.reward[0])))
        if out.terminated[0] or out.truncated[0]:
            break
    assert out is not None
    return Rollout(
        bool(out.success[0]), bool(out.collision[0]), len(actions), np.array(path), np.array(actions),
        np.array(rewards), np.concatenate(track) if len(track) > 1 else None,
    )  # fmt: skip


def rollout_solves(core: BatchedCore, r: Rollout) -> bool:
    """Goal reached collision-free; a fixed-shape formation must also have kept its shape."""
    return core.solves(r.success, r.path)


class MissionRollouts(NamedTuple):
    """Greedy episodes of every env of a core from its current state."""

    success: NDArray[np.bool_]
    collision: NDArray[np.bool_]
    steps: NDArray[np.int64]
    paths: NDArray[np.float64]
    """(T + 1, N, 3) poses, start first; an env's poses after its episode ended repeat its last one."""
    decision_s: float
    """Wall time of the decisions over the whole rollout: the policy's forward passes, and with a lookahead its
    simulation too."""


_BEST = 1e9


@one_blas_thread
def greedy_paths(core: BatchedCore, agent: Actor, lookahead: int = 0) -> MissionRollouts:
    """Greedy episodes of all N envs at once from their current state (no auto-reset), with their paths.

    With ``lookahead`` H > 0 every decision is the rollout algorithm's (Bertsekas' policy rollout) over the
    greedy policy: each allowed move is tried on a branch of the core (:meth:`GeneralistCore.branch`) and followed
    by H - 1 greedy moves; the move whose branch ends best is taken: arriving soonest, else still clear with the
    least geodesic distance to go, else colliding latest; a tie keeps the greedy move. So the policy can back out
    of a dead end it would have sailed into. With H at least the steps left in the episode the result is never
    worse than the greedy policy's (the greedy move's branch is the greedy episode itself; tested)."""
    import time

    tally = EpisodeTally(core)
    decide = 0.0
    obs = core.observe()
    for _ in range(core.config.max_steps):
        t0 = time.perf_counter()
        a = np.array(agent.greedy(obs, core.mask if core.shielded else None))
        if lookahead > 0:
            idx = np.flatnonzero(tally.running)
            a[idx] = _lookahead_moves(core, agent, idx, a[idx], lookahead)
        decide += time.perf_counter() - t0
        out = apply_actions(core, agent, a)
        obs = out.obs  # no auto-reset: the observation reached
        if not tally.add(core, out):
            break
    return tally.result(decide)


class EpisodeTally:
    """The outcome of N episodes of a core stepped together from its current state until all end (no
    auto-reset): success, collision, steps and the poses of every step, an ended episode's repeated."""

    def __init__(self, core: BatchedCore) -> None:
        n = core.num_envs
        self.running = np.ones(n, bool)
        self.success, self.collision = np.zeros(n, bool), np.zeros(n, bool)
        self.steps = np.zeros(n, np.int64)
        self.poses = [self._now(core)]

    @staticmethod
    def _now(core: BatchedCore) -> NDArray[np.float64]:
        return np.stack([core.x, core.y, core.phi], axis=-1).reshape(core.num_envs, 3)

    def add(self, core: BatchedCore, out: StepBatch) -> bool:
        """Count one step's outcome; whether any episode still runs."""
        self.success |= self.running & out.success
        self.collision |= self.running & out.collision
        self.steps += self.running
        self.poses.append(np.where(self.running[:, None], self._now(core), self.poses[-1]))
        self.running &= ~(out.terminated | out.truncated)
        return bool(self.running.any())

    def result(self, decide_s: float) -> MissionRollouts:
        return MissionRollouts(self.success, self.collision, self.steps, np.array(self.poses), decide_s)


def _lookahead_moves(
    core: BatchedCore, agent: Actor, idx: NDArray[np.intp], greedy: NDArray[np.integer], horizon: int
) -> NDArray[np.int64]:
    """The rollout algorithm's move for each env ``idx`` (see :func:`greedy_paths`); ``greedy``: their greedy
    moves."""
    k = core.n_actions
    rows, first = np.repeat(idx, k), np.tile(np.arange(k), idx.size)
    sim: Any = core.branch(rows)  # scored on the generalist's geodesic distance to go
    alive = sim.mask[np.arange(rows.size), first] if core.shielded else np.ones(rows.size, bool)
    allowed = alive.copy()
    outcome, ended = np.zeros(rows.size), np.zeros(rows.size)
    out = sim.step(first)
    for h in range(horizon):
        arrived, crashed = alive & out.success, alive & out.collision
        outcome[arrived], outcome[crashed], ended[arrived | crashed] = 1.0, -1.0, h
        alive &= ~(out.terminated | out.truncated)
        if not alive.any() or h + 1 == horizon:
            break
        out = sim.step(agent.greedy(out.obs, sim.mask if sim.shielded else None))
    score = np.where(outcome > 0, _BEST - ended, np.where(outcome < 0, ended - _BEST, -sim.to_go / sim.speed))
    score = np.where(allowed, score, -np.inf).reshape(idx.size, k)
    keep = score[np.arange(idx.size), greedy] >= score.max(axis=1)
    return np.where(keep, greedy, score.argmax(axis=1)).astype(np.int64)


def greedy_missions(core: BatchedCore, agent: Actor, seed: int = 0) -> dict[str, float]:
    """:func:`greedy_paths` of a core that draws its own missions, from the ones ``reset(seed)`` draws (the same
    for the same core and seed): the fractions that arrived collision-free and that collided, the mean length."""
    core.reset(seed=seed)
    ro = greedy_paths(core, agent)
    return {
        "success_rate": float(ro.success.mean()),
        "collision_rate": float(ro.collision.mean()),
        "mean_steps": float(ro.steps.mean()),
    }
