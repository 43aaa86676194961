"""Greedy rollouts: one episode of a trained policy from the scenario start, on a one-env core."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from usvnav.dqn import DQNAgent
from usvnav.envs.core import BatchedCore


class Rollout(NamedTuple):
    """A greedy episode from the scenario start."""

    success: bool
    collision: bool
    steps: int
    path: NDArray[np.float64]
    """(steps + 1, vessels, 3) poses ``(x, y, phi)``, start first."""
    actions: NDArray[np.int64]
    """(steps,) action indices taken."""


def greedy_rollout(core: BatchedCore, agent: DQNAgent) -> Rollout:
    """Greedy episode from the scenario start on a 1-env core (no auto-reset), among the allowed actions."""
    core.reset_envs(np.arange(1), start=core.scenario.start)
    path, actions = [core.poses(0)], []
    out = None
    for _ in range(core.config.max_steps):
        a = agent.greedy(core.observe(), core.mask if core.shielded else None)
        out = core.step(a)
        path.append(core.poses(0))
        actions.append(int(a[0]))
        if out.terminated[0] or out.truncated[0]:
            break
    assert out is not None
    return Rollout(bool(out.success[0]), bool(out.collision[0]), len(actions), np.array(path), np.array(actions))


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
    """Wall time of the policy's decisions (the forward passes) over the whole rollout."""


def greedy_paths(core: BatchedCore, agent: DQNAgent) -> MissionRollouts:
    """Greedy episodes of all N envs at once from their current state (no auto-reset), with their paths."""
    import time

    n = core.num_envs
    running = np.ones(n, bool)
    success, collision = np.zeros(n, bool), np.zeros(n, bool)
    steps = np.zeros(n, np.int64)
    poses = [np.stack([core.x, core.y, core.phi], axis=-1).reshape(n, 3)]
    decide = 0.0
    for _ in range(core.config.max_steps):
        t0 = time.perf_counter()
        a = agent.greedy(core.observe(), core.mask if core.shielded else None)
        decide += time.perf_counter() - t0
        out = core.step(a)
        success |= running & out.success
        collision |= running & out.collision
        steps += running
        now = np.stack([core.x, core.y, core.phi], axis=-1).reshape(n, 3)
        poses.append(np.where(running[:, None], now, poses[-1]))
        running &= ~(out.terminated | out.truncated)
        if not running.any():
            break
    return MissionRollouts(success, collision, steps, np.array(poses), decide)


def greedy_missions(core: BatchedCore, agent: DQNAgent, seed: int = 0) -> dict[str, float]:
    """:func:`greedy_paths` of a core that draws its own missions, from the ones ``reset(seed)`` draws (the same
    for the same core and seed): the fractions that arrived collision-free and that collided, the mean length."""
    core.reset(seed=seed)
    ro = greedy_paths(core, agent)
    return {
        "success_rate": float(ro.success.mean()),
        "collision_rate": float(ro.collision.mean()),
        "mean_steps": float(ro.steps.mean()),
    }
