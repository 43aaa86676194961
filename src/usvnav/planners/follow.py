"""Sailing a route: a pure-pursuit autopilot that crabs into the local current, through a single-USV core's own
physics (the vessel model, the current on the track sailed, the exact collision test)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.planners.common import resample
from usvnav.sea.currents import zermelo_uniform
from usvnav.sea.kinematics import wrap_angle

FOLLOW_TURNS = 13
"""Turns a safe autopilot (:func:`follow_routes`) tries, evenly over the turn limit, when its own would collide."""


def _clear_turns(core: Any, dphi: NDArray[np.float64], limit: float) -> NDArray[np.float64]:
    """``dphi``, or where that step collides the nearest of :data:`FOLLOW_TURNS` turns whose step does not (the
    core's own physics on a branch); unchanged where every one collides."""
    n = core.num_envs
    options = np.concatenate([dphi[:, None], np.linspace(-limit, limit, FOLLOW_TURNS)[None, :].repeat(n, 0)], 1)
    sim = core.branch(np.repeat(np.arange(n), options.shape[1]))
    hit = sim.step_turns(options.ravel(), masks=False).collision.reshape(n, -1)
    cost = np.where(hit, np.inf, np.abs(options - dphi[:, None]))
    best = options[np.arange(n), np.argmin(cost, axis=1)]
    return np.where(hit.all(axis=1), dphi, best)


def follow_routes(
    core: Any, routes: list[NDArray[np.float64]], lookahead_px: float | None = None, safe: bool = True
) -> Any:
    """Sail each env of ``core`` (a single-USV core, from its current state) along its route ``routes[i]``
    ((K, 2) px, start to goal area) with a pure-pursuit autopilot: every step it aims at the route point
    ``lookahead_px`` (default: the step length) beyond the point nearest the vessel (never going back along the
    route), and commands the heading through the water that points the ground velocity at it in the local
    current (Zermelo's heading of a uniform current, :func:`zermelo_uniform`; straight at it where the current is
    too strong), within the vessel's turn limit; ``safe``: where that step would collide (simulated on a branch
    of the core), the nearest clear turn instead (:func:`_clear_turns`), as a collision-avoiding autopilot would.
    So a plan is judged on the physics a learned policy faces: the vessel model, the current on the track
    sailed, the exact collision test. Returns
    :class:`usvnav.training.rollout.MissionRollouts` (with the poses of every step)."""
    from usvnav.training.rollout import EpisodeTally

    n = core.num_envs
    look = float(core.config.speed if lookahead_px is None else lookahead_px)
    dense = [resample(np.asarray(r, np.float64), 1.0) for r in routes]
    progress = np.zeros(n, np.int64)
    tally = EpisodeTally(core)
    limit = float(core.turn_limits_rad()[0])
    v_px = core.vessel.speed_mps / core.grid.metres_per_px
    tick = time.perf_counter()
    for _ in range(core.config.max_steps):
        tx, ty = np.empty(n), np.empty(n)
        for i, pts in enumerate(dense):
            window = pts[progress[i] : progress[i] + int(4 * look) + 8]
            d = np.hypot(window[:, 0] - core.x[i], window[:, 1] - core.y[i])
            progress[i] += int(np.argmin(d))
            j = min(progress[i] + int(round(look)), len(pts) - 1)
            tx[i], ty[i] = pts[j]
        cu = cv = np.zeros(n)
        if core.current is not None:
            u, v = core.current.velocity(core.x, core.y, core.t)
            cu, cv = np.asarray(u) / core.grid.metres_per_px, np.asarray(v) / core.grid.metres_per_px
        want = np.array(
            [zermelo_uniform(tx[i] - core.x[i], ty[i] - core.y[i], cu[i], cv[i], v_px)[1] for i in range(n)]
        )
        direct = np.arctan2(ty - core.y, tx - core.x)
        want = np.where(np.isfinite(want), want, direct)
        dphi = np.clip(wrap_angle(want - core.phi), -limit, limit)
        if safe:
            dphi = _clear_turns(core, dphi, limit)
        if not tally.add(core, core.step_turns(dphi, masks=False)):
            break
    return tally.result(time.perf_counter() - tick)
