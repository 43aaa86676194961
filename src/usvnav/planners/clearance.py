"""The safety margin every planner keeps from land: the mission inside the margin (a start or goal within it, at a
berth say, is left and entered by the shortest way), the search planners run on the margin's fine raster, the
geodesic that keeps the margin, and the reason a mission has no route that keeps it (the narrowest passage of the
widest route, and where it is).

The margin's geometry is :mod:`usvnav.maps.margin`'s; :func:`usvnav.plan` decides the margin from
``clearance_m`` (or ``clearance_px`` on a map without a scale), default :data:`usvnav.planners.DEFAULT_CLEARANCE_M`
(:data:`usvnav.planners.DEFAULT_CLEARANCE_PX` without a scale)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.maps.geodesic import geodesic_field
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario
from usvnav.maps.margin import MarginMap, margin_occupancy, route_clearance, segment_clearances
from usvnav.planners.common import Plan, polyline_collides

TRACE_MARGIN = 1
"""Fine cells the search planners grow the margin zone by, so that the polylines they trace (through cell
centres, or by gradient descent) stay off its closed squares: 1/4 px at the default scale."""


@dataclass(frozen=True)
class MarginMission:
    """A mission as the planners see it inside a margin: ``inner`` from where the vessel has left the margin to
    where it enters it again; ``lead_in`` the start itself where it lies within the margin (the route begins with
    the leg from it to ``inner.start``), ``lead_out`` the goal centre where the goal area holds no water keeping
    the margin (the route ends with the leg from ``inner``'s goal to it)."""

    keep: MarginMap
    mission: Scenario
    inner: Scenario
    lead_in: tuple[float, float] | None = None
    lead_out: tuple[float, float] | None = None

    @property
    def clearance_px(self) -> float:
        return self.keep.clearance_px


def _trace_free(keep: MarginMap) -> NDArray[np.bool_]:
    from scipy import ndimage

    size = 2 * TRACE_MARGIN + 1
    return ~ndimage.maximum_filter(keep.occ, size=size, mode="constant", cval=True)


def margin_mission(grid: OccupancyGrid, mission: Scenario, clearance_px: float) -> MarginMission:
    """The mission inside a margin of ``clearance_px`` (see :class:`MarginMission`). A start whose own point lies
    within the margin leaves it straight for the nearest water that keeps it and leads to the goal, at most the
    margin (and the raster's fine cell and trace) away; a goal area that holds no such water is entered from the
    nearest. :class:`MarginError` (with the reason) where no water keeps the margin, a start or goal is cut off
    from such water by a passage narrower than twice the margin, or the way out of the margin crosses land."""
    keep = MarginMap.build(grid, clearance_px)
    free = _trace_free(keep)
    k = keep.scale
    if not free.any():
        raise MarginError(f"no water on map {grid.name!r} keeps {length_text(grid, clearance_px)} from land")
    (sx, sy, phi), (gx, gy), half = mission.start, mission.goal, mission.goal_half
    toward = _toward(free, k, (sx, sy), (gx, gy), half)
    reach = clearance_px + (math.sqrt(2.0) + TRACE_MARGIN + 1) / k  # how far inside the margin a point can be

    def cut_off(why: str) -> MarginError:
        return MarginError(no_margin_reason(grid, mission, clearance_px) or why)

    start, lead_in = (sx, sy, phi), None
    if not _at(free, k, sx, sy):  # the start itself lies within the margin
        ex, ey, d = _nearest(toward, k, sx, sy)
        if d > reach or polyline_collides(grid, np.array([[sx, sy], [ex, ey]])):
            margin = length_text(grid, clearance_px)
            raise cut_off(f"no way out of the {margin} margin from the start leads to the goal")
        start, lead_in = (ex, ey, math.atan2(ey - sy, ex - sx)), (sx, sy)
    elif not _at(toward, k, sx, sy):  # it keeps the margin, in water a narrower passage cuts off from the goal
        raise cut_off(f"no route keeps {length_text(grid, clearance_px)} from land from the start to the goal")
    goal, lead_out = (gx, gy), None
    if not _window(toward, k, gx - half, gx + half, gy - half, gy + half).any():
        ex, ey, d = _nearest(toward, k, gx, gy)
        if d > reach + half * math.sqrt(2.0) or _window(free, k, gx - half, gx + half, gy - half, gy + half).any():
            raise cut_off(f"no route keeps {length_text(grid, clearance_px)} from land into the goal area")
        goal, lead_out = (ex, ey), (gx, gy)
    return MarginMission(keep, mission, Scenario(start, goal, half), lead_in, lead_out)


def _at(mask: NDArray[np.bool_], k: int, x: float, y: float) -> bool:
    """Whether the fine cell under the point (map px) is set in ``mask``."""
    ix, iy = int(math.floor(x * k)), int(math.floor(y * k))
    return bool(0 <= iy < mask.shape[0] and 0 <= ix < mask.shape[1] and mask[iy, ix])


def _nearest(mask: NDArray[np.bool_], k: int, x: float, y: float) -> tuple[float, float, float]:
    """The centre of the set fine cell of ``mask`` nearest to the point (map px), and its distance."""
    fy, fx = np.nonzero(mask)
    cx, cy = (fx + 0.5) / k, (fy + 0.5) / k
    d = np.hypot(cx - x, cy - y)
    i = int(np.argmin(d))
    return float(cx[i]), float(cy[i]), float(d[i])


def _toward(free: NDArray[np.bool_], k: int, start: tuple[float, float], goal: tuple[float, float], half: float
            ) -> NDArray[np.bool_]:  # fmt: skip
    """The fine water keeping the margin that a route from the start can use: the piece of it (8-connected, as the
    exact segment test lets a diagonal pass between two cells that touch at a corner only) that holds water of
    the goal area, the one nearest the start if several do, else the piece nearest the goal area's centre (the
    vessel enters the margin from there)."""
    from scipy import ndimage

    labels, count = ndimage.label(free, structure=np.ones((3, 3), bool))
    if count <= 1:
        return free
    (gx, gy), (sx, sy) = goal, start
    box = _window(labels, k, gx - half, gx + half, gy - half, gy + half)
    reach = np.unique(box[box > 0])
    if reach.size == 0:  # the goal area is inside the margin: the piece nearest its centre
        x, y, _ = _nearest(free, k, gx, gy)
        reach = np.array([labels[int(y * k), int(x * k)]])
    if reach.size > 1:  # the goal area spans pieces: the one nearest the start
        x, y, _ = _nearest(np.isin(labels, reach), k, sx, sy)
        reach = np.array([labels[int(y * k), int(x * k)]])
    return np.asarray(labels == reach[0])


class MarginError(MapError):
    """No route keeps the margin: the message says why (the narrowest passage and where it is, where known)."""


def margin_geodesic_at_start(mm: MarginMission) -> float:
    """The margin-keeping geodesic (map px) from ``inner``'s start; ``inf`` where no route keeps the margin."""
    k = mm.keep.scale
    g = margin_geodesic(mm)[int(mm.inner.start[1] * k), int(mm.inner.start[0] * k)]
    return math.inf if np.ma.is_masked(g) else float(g) / k


def _scaled(sc: Scenario, k: int) -> Scenario:
    return Scenario((sc.start[0] * k, sc.start[1] * k, sc.start[2]), (sc.goal[0] * k, sc.goal[1] * k), sc.goal_half * k)


@functools.lru_cache(maxsize=8)
def margin_geodesic(mm: MarginMission) -> np.ma.MaskedArray:
    """The fast-marching distance (fine px) to ``inner``'s goal area through the water that keeps the margin, on
    the margin's fine raster (cached for the last few missions)."""
    keep = mm.keep
    return geodesic_field(keep.fine_grid, _scaled(mm.inner, keep.scale), TRACE_MARGIN)


def coarse_field(mm: MarginMission) -> NDArray[np.float32]:
    """(H, W) :func:`margin_geodesic` in map px on the map's own cells (the least over each cell's fine cells;
    ``inf`` where none keeps the margin): the chart a generalist observes, and its progress."""
    k = mm.keep.scale
    fine = np.asarray(margin_geodesic(mm).filled(np.inf), np.float64) / k
    h, w = mm.keep.grid.height, mm.keep.grid.width
    return fine.reshape(h, k, w, k).min(axis=(1, 3)).astype(np.float32)


def search_on_margin(method: str, mm: MarginMission) -> Plan:
    """Fast marching, A* or the potential field planned on the margin's fine raster (their lengths scaled to
    match), back in map px, from ``inner.start`` into ``inner``'s goal area; ``collision`` means touching land."""
    from usvnav.planners.apf import apf_plan
    from usvnav.planners.astar import grid_plan
    from usvnav.planners.fmm import fmm_plan

    keep, k = mm.keep, mm.keep.scale
    fine, sc = keep.fine_grid, _scaled(mm.inner, k)
    try:
        if method == "fmm":
            plan = fmm_plan(fine, sc, margin=TRACE_MARGIN, step_px=0.5 * k)
        elif method == "astar":
            plan = grid_plan(fine, sc, margin=TRACE_MARGIN)
        else:
            plan = apf_plan(fine, sc, margin=TRACE_MARGIN, step_px=1.0 * k, influence_px=25.0 * k,
                            repulsion=2000.0 * k**3)  # fmt: skip
    except MapError:  # the goal area holds no margin water the search can reach
        return Plan(method, np.array([mm.inner.start[:2]]), False, False, math.nan, 0.0)
    points = plan.points / k
    collision = polyline_collides(keep.grid, points)
    keeps = not keep.raster.segment_blocked(points[:-1, 0], points[:-1, 1], points[1:, 0], points[1:, 1]).any()
    success = plan.success and keeps and not collision
    return replace(plan, points=points, success=success, collision=collision, geodesic_px=plan.geodesic_px / k)


def with_leads(mm: MarginMission, points: NDArray[np.float64], arrived: bool) -> NDArray[np.float64]:
    """The planned ``points`` (K, 2) with the leg out of the margin where the mission has one, and, for a route
    that ``arrived`` (inside ``inner``'s goal area), the leg from its end into the goal."""
    parts = [np.array([mm.lead_in])] if mm.lead_in is not None else []
    parts.append(np.asarray(points, np.float64)[:, :2])
    if mm.lead_out is not None and arrived:
        parts.append(np.array([mm.lead_out]))
    return np.concatenate(parts)


def margin_report(
    mm: MarginMission, grid: OccupancyGrid, points: NDArray[np.float64], arrived: bool
) -> dict[str, float | None]:
    """What the route (of :func:`with_leads`) gives the margin: the least exact clearance between leaving and
    entering it (``clearance_kept_px``; None: no such part) and the lengths of the legs inside it at either end
    (0 if none)."""
    pts = np.asarray(points, np.float64)[:, :2]
    lead_in = mm.lead_in is not None and len(pts) > 1
    lead_out = mm.lead_out is not None and arrived and len(pts) > 1 + lead_in
    inner = pts[int(lead_in) : len(pts) - int(lead_out)]
    kept = route_clearance(grid, inner) if len(inner) else None
    out_px = float(np.hypot(*(pts[1] - pts[0]))) if lead_in else 0.0
    in_px = float(np.hypot(*(pts[-1] - pts[-2]))) if lead_out else 0.0
    return {"clearance_px": mm.clearance_px, "clearance_kept_px": kept, "leaves_margin_px": out_px,
            "enters_margin_px": in_px}  # fmt: skip


def widest_passage(grid: OccupancyGrid, mission: Scenario, clearance_px: float, iters: int = 12
                   ) -> tuple[float, tuple[float, float] | None]:  # fmt: skip
    """The most any route from the start to the goal area can keep from land, below ``clearance_px`` (px; by
    bisection on whether the two are connected through the fine water keeping it), and where the widest route
    passes its narrowest point (None: not connected at all)."""
    from scipy import ndimage

    from usvnav.maps.margin import scale_for

    k = scale_for(grid)
    (sx, sy, _), (gx, gy), half = mission.start, mission.goal, mission.goal_half

    def connected(t: float) -> bool:
        """Whether water keeping ``t`` joins the start and the goal area, each allowed to lie within ``t`` of
        land (a vessel leaves and enters the margin by the shortest way: up to ``t`` px)."""
        occ = margin_occupancy(grid, t, k) if t > 0 else np.kron(grid.occ, np.ones((k, k), bool))
        # grown by the planners' own trace, so that what is reported is what they can sail (8-connected as they)
        occ = ndimage.maximum_filter(occ, size=2 * TRACE_MARGIN + 1, mode="constant", cval=True)
        labels, _ = ndimage.label(~occ, structure=np.ones((3, 3), bool))
        r = t + 1.0
        near_start = _window(labels, k, sx - r, sx + r, sy - r, sy + r)
        near_goal = _window(labels, k, gx - half - r, gx + half + r, gy - half - r, gy + half + r)
        return bool(np.intersect1d(near_start[near_start > 0], near_goal[near_goal > 0]).size)

    lo, hi = 0.0, float(clearance_px)
    if not connected(lo):
        return 0.0, None
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if connected(mid) else (lo, mid)
    where = None
    trace = lo - 1.0 / k  # a little inside the widest margin: room for the search to trace its route
    if trace > 0:
        try:
            mm = margin_mission(grid, mission, trace)
            plan = search_on_margin("fmm", mm)
            if len(plan.points) > 1:
                seg = segment_clearances(grid, plan.points)
                i = int(np.argmin(seg))
                where = (float(plan.points[i : i + 2, 0].mean()), float(plan.points[i : i + 2, 1].mean()))
        except MapError:
            pass
    return lo, where


def _window(a: NDArray[Any], k: int, x0: float, x1: float, y0: float, y1: float) -> NDArray[Any]:
    """The fine cells of ``a`` under the box ``[x0, x1] x [y0, y1]`` (map px), clipped to the map."""
    h, w = a.shape
    rows = slice(min(max(int(y0 * k), 0), h), min(max(int(math.ceil(y1 * k)), 0), h))
    cols = slice(min(max(int(x0 * k), 0), w), min(max(int(math.ceil(x1 * k)), 0), w))
    return a[rows, cols]


def length_text(grid: OccupancyGrid, px: float) -> str:
    """A length in metres on a map with a scale, else in px."""
    return f"{px * grid.metres_per_px:.0f} m" if grid.has_scale else f"{px:.2f} px"


def place(grid: OccupancyGrid, x: float, y: float) -> str:
    """A point as a reader names it: ``50.7891 N 1.1080 W`` on a georeferenced map, else ``(x, y) px``."""
    if grid.georef is not None and "transform" in grid.georef:
        from usvnav.maps.harbour import Georef, lat_lon_text

        lon, lat = Georef(grid.georef, grid.height).px_to_lonlat(np.array([x]), np.array([y]))
        return lat_lon_text(float(lat[0]), float(lon[0]))
    return f"({x:.1f}, {y:.1f}) px"


def no_margin_reason(grid: OccupancyGrid, mission: Scenario, clearance_px: float) -> str | None:
    """Why no route keeps ``clearance_px`` (the narrowest passage of the widest route and where it is), or None
    where some route does (the planner itself fell short)."""
    widest, where = widest_passage(grid, mission, clearance_px)
    if widest >= clearance_px * (1 - 1e-3):
        return None
    keep = length_text(grid, clearance_px)
    if widest == 0:
        return f"no route keeps {keep} from land: the start and the goal are not connected through water"
    if where is None:
        return f"no route keeps {keep} from land: the widest route keeps {length_text(grid, widest)}"
    return (
        f"no route keeps {keep} from land: the narrowest passage of the widest route, at {place(grid, *where)}, "
        f"keeps {length_text(grid, widest)} (about {length_text(grid, 2 * widest)} wide)"
    )
