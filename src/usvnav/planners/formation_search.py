"""A complete search over a shielded formation's joint actions: every arrival the shield allows (up to merging
states), to ask what the best policy under a shield could do."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.formation import JOINT_TABLE, N_JOINT, VESSEL_ACTIONS_RAD
from usvnav.envs.shape import pair_distances, range_error


@dataclass(frozen=True)
class FormationSearch:
    """What :func:`formation_search` found: every arrival's poses ``(T + 1, 3, 3)`` and whether it solves the task."""

    arrivals: list[NDArray[np.float64]]
    solves: list[bool]
    complete: bool
    """True when no depth held more than ``width`` distinct states: every trajectory the shield allows was searched
    (up to the merging of states within ``resolution_px``), so no arrival means no policy under this shield
    arrives, and no solving arrival means none solves."""
    states_per_depth: list[int]
    wall_s: float

    @property
    def solving(self) -> list[NDArray[np.float64]]:
        return [p for p, ok in zip(self.arrivals, self.solves) if ok]


def formation_search(
    core: Any,
    width: int = 20_000,
    weight: float = 1.0,
    resolution_px: float = 0.5,
    stop_at_solve: bool = True,
) -> FormationSearch:
    """Search the joint actions a formation core's shield allows from its env 0's state, breadth first: every
    allowed joint action of every state of a depth, each successor stepped on a :meth:`branch` of the core (the
    physics, the shield and the solve rule are the task's own), successors within ``resolution_px`` (and 0.01 rad)
    of each other merged. Where a depth holds more than ``width`` states only the best ``width`` go on (a beam: the
    leader's geodesic distance to go plus ``weight`` x the summed range error of the pairs, px) and the search is
    no longer ``complete``. Stops when no state is left, at the episode's length, or (``stop_at_solve``) at the
    first depth with a solving arrival. What it answers: whether the task, with this shield, can be solved from
    this start at all, which no amount of learning can change."""
    tick = time.perf_counter()
    lo, hi = core.pair_ranges
    cur = core.branch(np.zeros(1, np.intp))
    paths = np.stack([cur.x, cur.y, cur.phi], axis=-1)[:, None]  # (n, t + 1, vessel, 3)
    arrivals: list[NDArray[np.float64]] = []
    solves: list[bool] = []
    complete, sizes = True, []
    for _ in range(core.config.max_steps):
        n = cur.num_envs
        rows, acts = np.repeat(np.arange(n), N_JOINT), np.tile(np.arange(N_JOINT), n)
        allowed = cur.mask.ravel() if cur.shielded else np.ones(rows.size, bool)
        rows, acts = rows[allowed], acts[allowed]
        sim = cur.branch(rows)
        out = sim.step_turns(VESSEL_ACTIONS_RAD[JOINT_TABLE[acts]], masks=False)
        poses = np.stack([sim.x, sim.y, sim.phi], axis=-1)  # (m, vessel, 3)
        for i in np.flatnonzero(out.success):
            arrivals.append(np.concatenate([paths[rows[i]], poses[i][None]]))
            solves.append(bool(core.solves(True, arrivals[-1])))
        if stop_at_solve and any(solves):
            break
        live = np.flatnonzero(~out.collision & ~out.success & ~out.truncated)
        if live.size == 0:
            sizes.append(0)
            break
        key = np.concatenate(
            [np.round(poses[live, :, :2].reshape(live.size, 6) / resolution_px), np.round(poses[live, :, 2] / 0.01)],
            axis=1,
        ).astype(np.int64)
        live = live[np.sort(np.unique(key, axis=0, return_index=True)[1])]
        sizes.append(int(live.size))
        if live.size > width:
            complete = False
            error = np.abs(range_error(pair_distances(sim.x[live], sim.y[live]), lo, hi)).sum(axis=1)
            score = sim.geodesic_px(sim.x[live, 0], sim.y[live, 0]) + weight * error
            live = live[np.argsort(score, kind="stable")[:width]]
        cur = sim.branch(live)
        if cur.shielded:
            cur.mask = cur.shield_mask(cur.x, cur.y, cur.phi)
        paths = np.concatenate([paths[rows[live]], poses[live][:, None]], axis=1)
    return FormationSearch(arrivals, solves, complete, sizes, time.perf_counter() - tick)
