"""A per-vessel viability table: can a vessel at a pose still stay clear of land for the next H steps?

The exact shield of :class:`usvnav.envs.formation.FormationCore` enumerates 3^k heading sequences per vessel,
which stops being affordable beyond k = 3 or 4; yet at 30 px/step with 10 deg/step turns a vessel needs about 6
steps to turn away from a wall. This table answers the H-step question for every pose of a lattice at once, by
backward induction (a discrete viability kernel):

    V_0(s) = the cell centre is on water,    V_{k+1}(s) = V_0(s) and OR_a [ clear(s, a) and V_k(next(s, a)) ]

over cells of ``cell`` px and heading bins of 10 deg centred on the start heading's residue modulo 10 deg (the
actions turn by exactly one bin, so from the scenario start headings never leave the bin centres). Segments are
tested against land inflated by ``inflate`` px, which covers a pose's offset from its cell centre and heading
bin, so the table is a conservative estimate, not a proof; the exact segment test of the environment stays the
judge of collisions. Cells inside the goal area are viable (the episode ends there).

``survive`` counts the clear steps ahead of each pose up to the horizon with no such refuge (a follower's episode
goes on in the goal area), and ``steps_to_goal`` is the shortest lattice path into the goal area; the shield of
:class:`usvnav.envs.formation.FormationCore` couples the two (each follower must last as long as the leader still
needs), which, unlike a fixed horizon, the lattice can always keep up.
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from usvnav.maps.geometry import CollisionRaster, in_box
from usvnav.maps.grid import OccupancyGrid, Scenario
from usvnav.sea.kinematics import advance

N_HEADINGS = 36
MAX_STEPS = 200
"""Cap of :meth:`ViabilityTable.steps_to_goal` (and its value where the goal cannot be reached)."""
TURNS_BINS = (-1, 0, 1)
"""The per-vessel actions (-10, 0, +10 deg) in heading bins."""

_TABLES: weakref.WeakKeyDictionary[OccupancyGrid, dict[tuple[float, ...], ViabilityTable]] = weakref.WeakKeyDictionary()


class ViabilityTable:
    """``viable(x, y, phi)``: the lattice pose has a clear heading sequence of ``horizon`` steps."""

    def __init__(
        self,
        grid: OccupancyGrid,
        scenario: Scenario,
        speed: float,
        horizon: int,
        cell: float = 3.0,
        inflate: int = 3,
        robust: bool = False,
    ) -> None:
        self.cell = float(cell)
        self.horizon = int(horizon)
        self.offset = math.remainder(scenario.start[2], math.radians(10.0))
        h, w = grid.occ.shape
        self.ny, self.nx = int(math.ceil(h / cell)), int(math.ceil(w / cell))
        occ = grid.occ
        if inflate > 0:
            occ = ndimage.binary_dilation(occ, iterations=inflate)
        raster = CollisionRaster.build(OccupancyGrid(occ, f"{grid.name}-inflated-{inflate}"), 0)
        cy, cx = np.mgrid[0 : self.ny, 0 : self.nx]
        px, py = (cx.ravel() + 0.5) * cell, (cy.ravel() + 0.5) * cell
        n_cells = px.size
        free = ~raster.point_blocked(px, py)
        goal = in_box(px, py, scenario.goal[0], scenario.goal[1], scenario.goal_half)
        # The successor of a cell moving with heading bin hb1 (whatever bin it turned from): the cell of the
        # centre's end point; with ``robust``, every cell a pose anywhere in the cell can end in (up to half a
        # cell either way of that point: up to 2 x 2 cells), a state's value then the worst of theirs, so the
        # table holds for every pose of a cell, not only its centre. -1 when the segment is blocked or a cell is
        # off the map. One segment test per free cell and heading.
        half = 0.5 * cell - 1e-9
        corners = ((-half, -half), (-half, half), (half, -half), (half, half)) if robust else ((0.0, 0.0),)
        on_water = np.flatnonzero(free)
        succ = np.full((N_HEADINGS, len(corners), n_cells), -1, np.int32)
        sx, sy = px[on_water], py[on_water]
        for hb1 in range(N_HEADINGS):
            phi = self._angle(hb1)
            ex, ey, _ = advance(sx, sy, np.full_like(sx, phi), 0.0, speed)
            clear = ~raster.segment_blocked(sx, sy, ex, ey)
            for corner, (ox, oy) in enumerate(corners):
                ix, iy = np.floor((ex + ox) / cell).astype(np.int64), np.floor((ey + oy) / cell).astype(np.int64)
                ok = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny) & clear
                succ[hb1, corner, on_water[ok]] = hb1 * n_cells + iy[ok] * self.nx + ix[ok]
        nxt = np.stack([np.roll(succ, -turn, axis=0) for turn in TURNS_BINS], axis=1)  # (hb, action, corner, cell)
        refuge = np.tile(goal & free, N_HEADINGS)
        flat_next = nxt.transpose(1, 2, 0, 3).reshape(3, len(corners), -1)  # (action, corner, state)
        self._free, self._refuge, self._next = np.tile(free, N_HEADINGS), refuge, flat_next
        viable = self._free.copy()
        self._steps: NDArray[np.int16] | None = None
        afloat = self._free.copy()  # V_k without the goal as a refuge: a follower's episode goes on there
        survive = np.zeros(afloat.size, np.uint8)
        for k in range(1, self.horizon + 1):
            padded = np.append(viable, False)  # index -1 -> False
            viable = refuge | (self._free & padded[flat_next].all(axis=1).any(axis=0))
            afloat = self._free & np.append(afloat, False)[flat_next].all(axis=1).any(axis=0)
            survive[afloat] = k
        self.table = viable.reshape(N_HEADINGS, self.ny, self.nx)
        self.survive = survive.reshape(N_HEADINGS, self.ny, self.nx)
        """Largest k <= horizon for which the lattice pose has k clear steps ahead (the goal area no refuge)."""

    def steps_to_goal(self, x: NDArray[np.float64], y: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray:
        """Fewest steps from each pose's lattice state into the goal area for a vessel with this speed and turn
        limit (shortest path on the same lattice, land inflated as for viability): a time-to-go that, unlike the
        geodesic distance, knows the turning radius. Unreachable and off-map poses read ``MAX_STEPS``."""
        if self._steps is None:
            t = np.where(self._refuge, 0, MAX_STEPS).astype(np.int16)
            for _ in range(MAX_STEPS):
                best = np.append(t, np.int16(MAX_STEPS))[self._next].max(axis=1).min(axis=0) + np.int16(1)
                new = np.where(self._refuge, 0, np.where(self._free, np.minimum(best, MAX_STEPS), MAX_STEPS))
                new = new.astype(np.int16)
                if np.array_equal(new, t):
                    break
                t = new
            self._steps = t.reshape(N_HEADINGS, self.ny, self.nx)
        hb, iy, ix, inside = self._lattice(x, y, phi)
        out = np.full(np.shape(ix), float(MAX_STEPS))
        out[inside] = self._steps[hb[inside], iy[inside], ix[inside]]
        return out

    def _lattice(self, x: NDArray[np.float64], y: NDArray[np.float64], phi: NDArray[np.float64]) -> tuple[NDArray, ...]:
        """Heading bin, row, column of each pose's lattice state, and whether it lies on the map."""
        ix = np.floor(np.asarray(x) / self.cell).astype(np.int64)
        iy = np.floor(np.asarray(y) / self.cell).astype(np.int64)
        hb = np.round((np.asarray(phi) - self.offset) / math.radians(10.0)).astype(np.int64) % N_HEADINGS
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        return hb, iy, ix, inside

    def _angle(self, hb: int) -> float:
        return self.offset + math.radians(10.0) * hb

    def leader_needs(
        self, x: NDArray[np.float64], y: NDArray[np.float64], phi: NDArray[np.float64]
    ) -> tuple[NDArray[np.bool_], NDArray]:
        """For leader poses: whether the goal area is reachable on the lattice, and how many clear steps each
        follower then needs (the leader's steps to go, capped at the horizon): the coupled shield's condition is
        ``reachable and survival(follower) >= need``."""
        to_go = self.steps_to_goal(x, y, phi)
        return to_go < MAX_STEPS, np.minimum(to_go, self.horizon)

    def survival(self, x: NDArray[np.float64], y: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.int64]:
        """Clear steps ahead (capped at the horizon) of each pose's lattice state; 0 off the map or on land."""
        hb, iy, ix, inside = self._lattice(x, y, phi)
        out = np.zeros(np.shape(ix), np.int64)
        out[inside] = self.survive[hb[inside], iy[inside], ix[inside]]
        return out

    def viable(self, x: NDArray[np.float64], y: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Table lookup for poses (any shape); poses off the map are not viable."""
        hb, iy, ix, inside = self._lattice(x, y, phi)
        out = np.zeros(np.shape(ix), bool)
        out[inside] = self.table[hb[inside], iy[inside], ix[inside]]
        return out

    @staticmethod
    def build(
        grid: OccupancyGrid, scenario: Scenario, speed: float, horizon: int, cell: float = 3.0, robust: bool = False
    ) -> ViabilityTable:
        """One table per (map, mission, speed, horizon, cell, robust), shared by every core built on them; land is
        inflated by ``max(2, ceil(cell))`` px (a pose's offset from its cell centre, and a margin)."""
        key = (*scenario.start, *scenario.goal, scenario.goal_half, float(speed), float(horizon), float(cell), robust)
        per_grid = _TABLES.setdefault(grid, {})
        if key not in per_grid:
            per_grid[key] = ViabilityTable(grid, scenario, speed, horizon, cell, max(2, math.ceil(cell)), robust)
        return per_grid[key]
