"""Missions on many maps: goals with their fast-marching fields, and the starts each goal admits.

A :class:`MissionPool` holds, for ``goals_per_map`` goals on each of a set of equal-sized maps, the geodesic
distance (px) from every cell to the goal area through water kept ``margin`` px from land (scikit-fmm), and the
cells a mission may start from: water ``start_clearance`` px clear of land whose geodesic distance to the goal
area lies in ``[min_px, max_px]``. A mission is then one gather: pick a pool entry, pick one of its starts. Every
mission of a pool is connected through navigable water by construction (tested).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from usvnav.maps.geodesic import geodesic_field
from usvnav.maps.geometry import reachable_mask
from usvnav.maps.grid import LatLon, MapError, OccupancyGrid, Scenario


@dataclass(frozen=True)
class MissionPool:
    """Goals on a set of maps (P entries) with their geodesic fields and admissible starts."""

    map_index: NDArray[np.int64]
    """(P,) the map of each goal."""
    goals: NDArray[np.float64]
    """(P, 2) goal centres (px, the map's own frame)."""
    goal_half: float
    """Half-size (px) of every goal area."""
    fields: NDArray[np.float32]
    """(P, H, W) geodesic distance (px) from each cell to the goal area; ``inf`` where water is not connected."""
    starts: NDArray[np.int64]
    """Admissible start cells (``iy * W + ix``) of all goals, concatenated in pool order."""
    offsets: NDArray[np.int64]
    """(P + 1,) goal ``p``'s starts are ``starts[offsets[p]:offsets[p + 1]]``."""

    @property
    def size(self) -> int:
        return int(self.goals.shape[0])

    def sample(self, rng: np.random.Generator, n: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """``n`` missions: pool entries (P indices) and start points (n, 2), uniform over entries, then over each
        entry's start cells (a point uniform within the cell)."""
        entry = rng.integers(0, self.size, n)
        count = self.offsets[entry + 1] - self.offsets[entry]
        cell = self.starts[self.offsets[entry] + (rng.random(n) * count).astype(np.int64)]
        w = self.fields.shape[2]
        iy, ix = np.divmod(cell, w)
        xy = np.stack([ix + rng.random(n), iy + rng.random(n)], axis=1)
        return entry, xy

    def geodesic(self, entry: NDArray[np.int64], x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray:
        """Geodesic distance (px) to each entry's goal area from the cell under each point (``inf`` off the map
        and on land)."""
        _, h, w = self.fields.shape
        ix, iy = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
        inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        cell = (np.asarray(entry, np.int64) * h + iy) * w + ix  # one flat gather (three index arrays cost more)
        out: NDArray[np.float64] = np.where(inside, self.fields.reshape(-1).take(np.where(inside, cell, 0)), np.inf)
        return out


def build_pool(
    grids: list[OccupancyGrid],
    goals_per_map: int,
    rng: np.random.Generator,
    goal_half: float = 10.0,
    min_px: float = 40.0,
    max_px: float = 400.0,
    margin: int = 2,
    start_clearance: int = 4,
) -> MissionPool:
    """A pool of ``goals_per_map`` goals on each map (all maps of one size); see the module docstring. A goal
    whose admissible starts are empty is redrawn (up to 20 times, then the map is refused)."""
    if not grids:
        raise MapError("a mission pool needs at least one map")
    shape = grids[0].occ.shape
    if any(g.occ.shape != shape for g in grids):
        raise MapError("the maps of a mission pool must all have the same size")
    h, w = shape
    entries: list[tuple[int, float, float, NDArray[np.float32], NDArray[np.int64]]] = []
    for m, grid in enumerate(grids):
        goal_cells = np.flatnonzero(reachable_mask(grid.occ, int(np.ceil(goal_half)) // 2 + margin)[1])
        clear = reachable_mask(grid.occ, start_clearance)[1].ravel()
        if goal_cells.size == 0 or not clear.any():
            raise MapError(f"map {grid.name!r} has no water clear enough for missions")
        for _ in range(goals_per_map):
            for _attempt in range(20):
                gy, gx = np.divmod(int(rng.choice(goal_cells)), w)
                goal = (gx + 0.5, gy + 0.5)
                d = geodesic_field(grid, Scenario((goal[0], goal[1], 0.0), goal, goal_half), margin)
                field = np.asarray(d.filled(np.inf), np.float32)
                flat = field.ravel()
                starts = np.flatnonzero(clear & (flat >= min_px) & (flat <= max_px))
                if starts.size:
                    entries.append((m, goal[0], goal[1], field, starts))
                    break
            else:
                raise MapError(f"map {grid.name!r}: no goal with starts {min_px:g}-{max_px:g} px away")
    counts = np.array([e[4].size for e in entries])
    return MissionPool(
        map_index=np.array([e[0] for e in entries], np.int64),
        goals=np.array([(e[1], e[2]) for e in entries], np.float64),
        goal_half=float(goal_half),
        fields=np.stack([e[3] for e in entries]),
        starts=np.concatenate([e[4] for e in entries]).astype(np.int64),
        offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
    )


def mission_pool(
    grid: OccupancyGrid, scenarios: list[Scenario], margin: int = 2, fields: list[NDArray[np.float32]] | None = None
) -> MissionPool:
    """A pool of given missions on one map (entry ``k`` = ``scenarios[k]``; each admits just its own start):
    what a trained generalist is evaluated on. All goal areas must have one half-size. ``fields``: the geodesic
    of each mission (H, W) where it is not the plain one kept ``margin`` px from land (a safety margin's)."""
    halves = {float(s.goal_half) for s in scenarios}
    if len(halves) != 1:
        raise MapError("the missions of one pool share one goal half-size")
    if fields is None:
        fields = [np.asarray(geodesic_field(grid, sc, margin).filled(np.inf), np.float32) for sc in scenarios]
    starts = []
    w = grid.occ.shape[1]
    for sc in scenarios:
        starts.append(int(sc.start[1]) * w + int(sc.start[0]))
    return MissionPool(
        map_index=np.zeros(len(scenarios), np.int64),
        goals=np.array([sc.goal for sc in scenarios], np.float64),
        goal_half=halves.pop(),
        fields=np.stack(fields),
        starts=np.array(starts, np.int64),
        offsets=np.arange(len(scenarios) + 1, dtype=np.int64),
    )


@dataclass(frozen=True)
class Atlas:
    """Maps of one size tiled into one grid with land between them, so the exact raster geometry of one grid
    (segment test, range rays) serves vessels on every map in one batched call. A vessel on map ``m`` at
    ``(x, y)`` is at ``origins[m] + (x, y)`` in the atlas; leaving its map means touching land, which is what
    leaving a map is anyway."""

    grid: OccupancyGrid
    origins: NDArray[np.float64]
    """(M, 2) south-west corner of each map in the atlas (px)."""


def tile_maps(grids: list[OccupancyGrid], gap: int = 4) -> Atlas:
    """The atlas of equal-sized maps: a near-square arrangement, ``gap`` px of land between and around them."""
    if not grids:
        raise MapError("an atlas needs at least one map")
    h, w = grids[0].occ.shape
    if any(g.occ.shape != (h, w) for g in grids):
        raise MapError("the maps of an atlas must all have the same size")
    cols = int(np.ceil(np.sqrt(len(grids))))
    rows = int(np.ceil(len(grids) / cols))
    occ = np.ones((gap + rows * (h + gap), gap + cols * (w + gap)), bool)
    origins = np.zeros((len(grids), 2))
    for m, g in enumerate(grids):
        r, c = divmod(m, cols)
        oy, ox = gap + r * (h + gap), gap + c * (w + gap)
        occ[oy : oy + h, ox : ox + w] = g.occ
        origins[m] = (ox, oy)
    return Atlas(OccupancyGrid(occ, f"atlas-{len(grids)}"), origins)


DEFAULT_GOAL_HALF_PX = 10.0
"""Half-size (px) of a goal area given without one."""


def mission_on(
    grid: OccupancyGrid,
    start: Sequence[float] | LatLon | None = None,
    goal: Sequence[float] | LatLon | None = None,
    goal_half: float | None = None,
    margin: int = 2,
) -> Scenario:
    """The mission a user asks for on ``grid``, checked (start and goal on water, connected through water kept
    ``margin`` px from land: :func:`usvnav.maps.generate.check_scenario`).

    ``start`` and ``goal`` are px (``(x, y[, heading_deg])``, heading counter-clockwise from east) or, on a
    georeferenced map, :class:`LatLon` (bearing clockwise from north); neither: the map's own mission. A start
    without a heading faces the goal. ``goal_half``: the goal area's half-size, px (metres for a LatLon goal);
    default the map's own, else 10 px."""
    from usvnav.maps.generate import check_scenario

    if (start is None) != (goal is None):
        raise MapError("give both a start and a goal, or neither (the map's own mission)")
    if start is None or goal is None:
        if grid.scenario is None:
            raise MapError(f"map {grid.name!r} has no mission of its own: give a start (x, y, heading) and a goal")
        mission = grid.scenario if goal_half is None else replace(grid.scenario, goal_half=float(goal_half))
    elif isinstance(start, LatLon) or isinstance(goal, LatLon):
        mission = _geo_mission(grid, start, goal, goal_half)
    else:
        mission = _px_mission(start, goal, DEFAULT_GOAL_HALF_PX if goal_half is None else goal_half)
    check_scenario(grid, mission, margin=margin)
    return mission


def _px_mission(start: Sequence[float], goal: Sequence[float], goal_half: float) -> Scenario:
    if len(goal) != 2 or len(start) not in (2, 3):
        raise MapError(
            f"a start is (x, y[, heading_deg]) and a goal (x, y) in px; got {tuple(start)} and {tuple(goal)}"
        )
    x, y = float(start[0]), float(start[1])
    gx, gy = float(goal[0]), float(goal[1])
    phi = math.radians(float(start[2])) if len(start) == 3 else math.atan2(gy - y, gx - x)
    return Scenario((x, y, phi), (gx, gy), float(goal_half))


def _geo_mission(
    grid: OccupancyGrid, start: Sequence[float] | LatLon, goal: Sequence[float] | LatLon, goal_half_m: float | None
) -> Scenario:
    from usvnav.maps.harbour import geo_scenario

    if not (isinstance(start, LatLon) and isinstance(goal, LatLon)):
        raise MapError("give the start and the goal both in px or both as LatLon, not one of each")
    if grid.georef is None or "transform" not in grid.georef:
        raise MapError(f"map {grid.name!r} has no georeference: give the start and the goal in px")
    box = grid.georef.get("bbox")
    for what, p in (("start", start), ("goal", goal)):
        if not (-90.0 <= p.lat <= 90.0 and -180.0 <= p.lon <= 360.0):
            raise MapError(f"{what} latitude {p.lat:g}, longitude {p.lon:g} is not a WGS84 position (lat, lon)")
        if box and not (box["lat_min"] <= p.lat <= box["lat_max"] and box["lon_min"] <= p.lon <= box["lon_max"]):
            swapped = box["lat_min"] <= p.lon <= box["lat_max"] and box["lon_min"] <= p.lat <= box["lon_max"]
            raise MapError(
                f"{what} latitude {p.lat:g}, longitude {p.lon:g} is outside map {grid.name!r} (latitude "
                f"{box['lat_min']:g} to {box['lat_max']:g}, longitude {box['lon_min']:g} to {box['lon_max']:g})"
                + ("; latitude and longitude swapped?" if swapped else "")
            )
    half_m = DEFAULT_GOAL_HALF_PX * grid.metres_per_px if goal_half_m is None else float(goal_half_m)
    bearing = start.bearing_deg
    mission = geo_scenario(grid, (start.lat, start.lon, 0.0 if bearing is None else float(bearing)),
                           (goal.lat, goal.lon), half_m)  # fmt: skip
    if bearing is None:  # face the goal along the straight line on the map
        (x, y, _), (gx, gy) = mission.start, mission.goal
        mission = replace(mission, start=(x, y, math.atan2(gy - y, gx - x)))
    return mission
