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
