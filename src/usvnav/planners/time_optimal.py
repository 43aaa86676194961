"""The fastest route through a current (Zermelo's problem on the map): a lattice search over time-varying
currents, pulled straight where a straight leg is no slower, with the heading through the water of every leg."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from usvnav.evaluation.export import add_lat_lon
from usvnav.evaluation.metrics import path_metrics
from usvnav.maps.geodesic import blocked_with_margin
from usvnav.maps.geometry import CollisionRaster
from usvnav.maps.grid import OccupancyGrid, Scenario
from usvnav.sea.currents import zermelo_uniform

if TYPE_CHECKING:
    from usvnav.maps.margin import MarginMap

ZERMELO_RADIUS = 3
"""The lattice's moves: every offset (dx, dy) with max(|dx|, |dy|) <= 3 and no common divisor (32 headings,
18.4 deg apart at most), before the any-angle smoothing."""
PULL_TOLERANCE = 0.01
"""A straight leg replaces the lattice route it spans when it is at most 1% slower by :func:`leg_times` (the
lattice's moves sample the current at their midpoints, a leg at 64 points: the two estimates differ slightly,
and the lattice's own heading error is up to 1.3%)."""
CURRENT_SLICE_S = 600.0
"""Time between the samples of a time-varying current the search interpolates between (s)."""


@dataclass(frozen=True)
class TimedPlan:
    """A time-optimal route: ``points`` (K, 2) px, the time ``times_s`` (K,) at each, the heading through the
    water ``headings`` (K - 1,) rad (world frame) of each straight leg, and ``arrival_s``; ``success`` False when
    the goal cannot be reached (``reason`` says why)."""

    points: NDArray[np.float64]
    times_s: NDArray[np.float64]
    headings: NDArray[np.float64]
    arrival_s: float
    success: bool
    reason: str
    planning_s: float


def _stencil(radius: int) -> NDArray[np.int64]:
    offsets = [
        (dx, dy)
        for dx in range(-radius, radius + 1)
        for dy in range(-radius, radius + 1)
        if (dx, dy) != (0, 0) and math.gcd(abs(dx), abs(dy)) == 1
    ]
    return np.array(offsets, np.int64)


_CLEAR: dict[tuple[CollisionRaster, int], tuple[NDArray[np.int64], NDArray[np.bool_]]] = {}


def _lattice_edges(raster: Any, free: NDArray[np.bool_], radius: int) -> tuple[NDArray[np.int64], NDArray]:
    """The stencil and, per move, which cell centres it leaves along a segment the exact test finds clear."""
    key = (raster, radius)
    if key not in _CLEAR:
        offsets = _stencil(radius)
        h, w = free.shape
        iy, ix = np.nonzero(free)
        clear = np.zeros((len(offsets), h, w), bool)
        for k, (dx, dy) in enumerate(offsets):
            tx, ty = ix + dx, iy + dy
            ok = (tx >= 0) & (tx < w) & (ty >= 0) & (ty < h)
            ok[ok] = free[ty[ok], tx[ok]]
            sel = np.flatnonzero(ok)
            if sel.size:
                x0: NDArray[np.float64] = (ix[sel] + 0.5).astype(np.float64)
                y0: NDArray[np.float64] = (iy[sel] + 0.5).astype(np.float64)
                blocked = raster.segment_blocked(x0, y0, x0 + dx, y0 + dy)
                clear[k, iy[sel[~blocked]], ix[sel[~blocked]]] = True
        _CLEAR[key] = (offsets, clear)
    return _CLEAR[key]


def _search_kernel() -> Any:
    import heapq

    import numba

    @numba.njit(cache=True)
    def search(clear, offsets, cu, cv, slice_s, t0, speed, start, goal):  # type: ignore[no-untyped-def]
        n_k, h, w = clear.shape
        n_slices = cu.shape[0]
        best = np.full(h * w, np.inf)
        parent = np.full(h * w, -1, np.int64)
        best[start] = t0
        heap = [(t0, start)]
        while heap:
            t, node = heapq.heappop(heap)
            if t > best[node]:
                continue
            iy, ix = node // w, node % w
            if goal[iy, ix]:
                return best, parent, node
            s = min(max((t - t0) / slice_s, 0.0), n_slices - 1.0)
            s0 = min(int(s), n_slices - 2) if n_slices > 1 else 0
            fs = s - s0 if n_slices > 1 else 0.0
            for k in range(n_k):
                if not clear[k, iy, ix]:
                    continue
                dx, dy = offsets[k, 0], offsets[k, 1]
                length = math.sqrt(dx * dx + dy * dy)
                # the current at the move's midpoint (bilinear between cell centres, linear in time)
                mx = min(max(ix + 0.5 * dx, 0.0), w - 1.0)
                my = min(max(iy + 0.5 * dy, 0.0), h - 1.0)
                jx, jy = min(int(mx), w - 2), min(int(my), h - 2)
                fx, fy = mx - jx, my - jy
                c0 = c1 = 0.0
                for si, ws in ((s0, 1.0 - fs), (min(s0 + 1, n_slices - 1), fs)):
                    if ws == 0.0:
                        continue
                    for q in range(2):
                        f = cu if q == 0 else cv
                        bottom = (1 - fx) * f[si, jy, jx] + fx * f[si, jy, jx + 1]
                        top = (1 - fx) * f[si, jy + 1, jx] + fx * f[si, jy + 1, jx + 1]
                        if q == 0:
                            c0 += ws * ((1 - fy) * bottom + fy * top)
                        else:
                            c1 += ws * ((1 - fy) * bottom + fy * top)
                ex, ey = dx / length, dy / length
                along, across = c0 * ex + c1 * ey, c0 * ey - c1 * ex
                disc = speed * speed - across * across
                if disc < 0.0:
                    continue
                g = along + math.sqrt(disc)
                if g <= 1e-9:
                    continue
                nxt = (iy + dy) * w + (ix + dx)
                tn = t + length / g
                if tn < best[nxt]:
                    best[nxt] = tn
                    parent[nxt] = node
                    heapq.heappush(heap, (tn, nxt))
        return best, parent, -1

    return search


_KERNEL: list[Any] = []


def leg_times(
    x0: float, y0: float, x1: NDArray[np.float64], y1: NDArray[np.float64], t0: float, current: Any,
    speed_px: float, metres_per_px: float, pieces: int = 64,
) -> NDArray[np.float64]:  # fmt: skip
    """Time (s) to sail straight from (x0, y0) to each (x1, y1) px departing at ``t0``, the ground track held on the
    line (the heading cancels the cross-current), each leg in ``pieces`` pieces with the current at each piece's
    midpoint at the time it is reached; ``inf`` where the current is too strong."""
    dx, dy = np.asarray(x1) - x0, np.asarray(y1) - y0
    dist = np.hypot(dx, dy)
    ex, ey = dx / np.maximum(dist, 1e-12), dy / np.maximum(dist, 1e-12)
    t = np.full(dist.shape, float(t0))
    piece = dist / pieces
    for i in range(pieces):
        f = (i + 0.5) / pieces
        if current is None:
            cu = cv = np.zeros_like(dist)
        else:
            cu, cv = current.velocity(x0 + f * dx, y0 + f * dy, np.where(np.isfinite(t), t, t0))
            cu, cv = np.asarray(cu) / metres_per_px, np.asarray(cv) / metres_per_px
        along, across = cu * ex + cv * ey, cu * ey - cv * ex
        disc = speed_px**2 - across**2
        g = along + np.sqrt(np.maximum(disc, 0.0))
        ok = (disc >= 0.0) & (g > 1e-9)
        t = np.where(ok, t + piece / np.where(ok, g, 1.0), np.inf)
    return np.where(dist > 0, t, float(t0))


def time_optimal_plan(
    grid: OccupancyGrid, scenario: Scenario, current: Any, speed_mps: float, t0: float = 0.0, margin: int = 2,
    radius: int = ZERMELO_RADIUS, horizon_s: float | None = None, keep: MarginMap | None = None,
) -> TimedPlan:  # fmt: skip
    """The fastest route from the start into the goal area for a vessel of ``speed_mps`` through the water in
    ``current`` (a :class:`usvnav.sea.currents.CurrentField` or None), departing at ``t0`` s: Zermelo's
    navigation problem on the map.

    A time-dependent Dijkstra search on the lattice of water cell centres (land grown by ``margin`` px; every
    move of the :data:`ZERMELO_RADIUS` stencil whose segment the exact raster test finds clear), each move's
    time from the ground speed the current at its midpoint allows at the time it is reached (time-varying fields
    are sampled every :data:`CURRENT_SLICE_S` s up to ``horizon_s``, default 12.42 h, and interpolated). Then the
    lattice route is pulled straight: from each waypoint, the farthest later one reachable along a clear straight
    leg at most :data:`PULL_TOLERANCE` slower than the lattice route between them (:func:`leg_times`). In a
    uniform current on open water the result is the analytic straight-line solution (:func:`zermelo_uniform`;
    tested). ``keep``: a safety margin the lattice and every leg keep from land instead (the cell centres and
    segments clear of :class:`usvnav.maps.margin.MarginMap`'s zone).
    """
    tick = time.perf_counter()
    mpp = grid.metres_per_px
    speed_px = speed_mps / mpp
    free, raster, margin_text = _water(grid, margin, keep)
    offsets, clear = _lattice_edges(raster, free, radius)
    sx, sy = scenario.start[0], scenario.start[1]
    gx, gy = scenario.goal
    yy, xx = np.mgrid[0 : grid.height, 0 : grid.width] + 0.5
    goal = free & (np.abs(xx - gx) <= scenario.goal_half) & (np.abs(yy - gy) <= scenario.goal_half)
    six, siy = int(sx), int(sy)

    def failed(reason: str) -> TimedPlan:
        empty = np.zeros((0,))
        return TimedPlan(
            np.array([[sx, sy]]), np.array([t0]), empty, math.inf, False, reason, time.perf_counter() - tick
        )

    if not (0 <= six < grid.width and 0 <= siy < grid.height) or not free[siy, six]:
        return failed(f"the start is within {margin_text} of land")
    if not goal.any():
        return failed(f"the goal area has no water {margin_text} from land")
    cu, cv = _current_slices(grid, current, t0, horizon_s)
    if not _KERNEL:
        _KERNEL.append(_search_kernel())
    best, parent, end = _KERNEL[0](
        clear, offsets, np.ascontiguousarray(cu), np.ascontiguousarray(cv), CURRENT_SLICE_S, float(t0),
        float(speed_px), siy * grid.width + six, goal,
    )  # fmt: skip
    if end < 0:
        return failed("no route: the goal area cannot be reached (land, or a current faster than the vessel)")
    pts, lattice_t = _lattice_route(best, parent, int(end), grid.width)
    if math.hypot(pts[0, 0] - sx, pts[0, 1] - sy) > 1e-9:  # from the start itself to its cell's centre
        pts = np.vstack([[sx, sy], pts])
        first = leg_times(sx, sy, pts[1:2, 0], pts[1:2, 1], t0, current, speed_px, mpp)[0]
        lattice_t = np.concatenate([[t0], lattice_t + (first - t0)])
    pts, t_pts = _pull_straight(pts, lattice_t, raster, current, speed_px, mpp)
    headings = np.array(
        [_leg_heading(pts[i], pts[i + 1], t_pts[i], current, speed_px, mpp) for i in range(len(pts) - 1)]
    )
    return TimedPlan(pts, t_pts, headings, float(t_pts[-1]), True, "", time.perf_counter() - tick)


def _water(grid: OccupancyGrid, margin: int, keep: MarginMap | None) -> tuple[NDArray[np.bool_], Any, str]:
    """The lattice's cells, the raster its legs are tested on, and the margin in words: land grown by ``margin``
    px, or the cells and segments clear of ``keep``'s margin zone."""
    if keep is None:
        raster = CollisionRaster.grown(grid, margin) if margin > 0 else CollisionRaster.build(grid, 0)
        return ~blocked_with_margin(grid, margin), raster, f"{margin} px"
    yc, xc = np.mgrid[0 : grid.height, 0 : grid.width] + 0.5  # the margin replaces the plain growth of land
    keeps = f"{keep.clearance_px * grid.metres_per_px:.0f} m" if grid.has_scale else f"{keep.clearance_px:g} px"
    return keep.free(xc, yc), keep.raster, keeps


def _current_slices(
    grid: OccupancyGrid, current: Any, t0: float, horizon_s: float | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The current's east and north components in px/s on every cell, (slices, H, W): one slice for a calm or
    stationary field, else one every :data:`CURRENT_SLICE_S` s from ``t0`` over ``horizon_s`` (default one M2
    period)."""
    from usvnav.sea.currents import M2_PERIOD_S

    if current is None:
        cu = np.zeros((1, grid.height, grid.width))
        return cu, cu
    if current.stationary:
        times = np.array([t0])
    else:
        horizon = M2_PERIOD_S if horizon_s is None else horizon_s
        times = t0 + np.arange(0.0, horizon + CURRENT_SLICE_S, CURRENT_SLICE_S)
    samples = [current.sample_grid(grid, float(t)) for t in times]
    mpp = grid.metres_per_px
    return np.stack([s[0] for s in samples]) / mpp, np.stack([s[1] for s in samples]) / mpp


def _lattice_route(
    best: NDArray[np.float64], parent: NDArray[np.int64], end: int, width: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The search's route to cell ``end`` (its parents back to the start) as cell centres, with its times."""
    nodes = [end]
    while parent[nodes[-1]] >= 0:
        nodes.append(int(parent[nodes[-1]]))
    nodes.reverse()
    pts = np.array([[n % width + 0.5, n // width + 0.5] for n in nodes])
    return pts, best[np.array(nodes)]


def _pull_straight(
    pts: NDArray[np.float64], times: NDArray[np.float64], raster: Any, current: Any, speed_px: float,
    mpp: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # fmt: skip
    """The any-angle smoothing of :func:`time_optimal_plan`."""
    out, out_t = [pts[0]], [times[0]]
    i, t_i = 0, float(times[0])
    last = len(pts) - 1
    while i < last:
        later = np.arange(i + 1, last + 1)
        legs = leg_times(pts[i, 0], pts[i, 1], pts[later, 0], pts[later, 1], t_i, current, speed_px, mpp)
        blocked = raster.segment_blocked(np.full(later.size, pts[i, 0]), np.full(later.size, pts[i, 1]),
                                         pts[later, 0], pts[later, 1])  # fmt: skip
        ok = ~blocked & (legs - t_i <= (times[later] - times[i]) * (1.0 + PULL_TOLERANCE) + 1e-9)
        ok[0] = True  # the lattice's own next move (its segment is clear, its time the lattice's)
        j = int(later[np.flatnonzero(ok)[-1]])
        t_i = float(legs[j - i - 1]) if ok[j - i - 1] and math.isfinite(legs[j - i - 1]) else float(times[j])
        # times[] are the lattice's arrival times from times[i]; shift them to this route's clock
        times = times + (t_i - times[j])
        out.append(pts[j])
        out_t.append(t_i)
        i = j
    return np.array(out), np.array(out_t)


def _leg_heading(p: NDArray[np.float64], q: NDArray[np.float64], t: float, current: Any, speed_px: float, mpp: float
                 ) -> float:  # fmt: skip
    """Heading through the water (rad) that holds the ground track on the leg p -> q, the current at its start."""
    cu = cv = 0.0
    if current is not None:
        u, v = current.velocity(np.array([p[0]]), np.array([p[1]]), t)
        cu, cv = float(np.asarray(u).ravel()[0]) / mpp, float(np.asarray(v).ravel()[0]) / mpp
    return zermelo_uniform(q[0] - p[0], q[1] - p[1], cu, cv, speed_px)[1]


def time_optimal_json(
    grid: OccupancyGrid, scenario: Scenario, plan: TimedPlan, map_name: str, vessel: str, current: str | None,
    wind: str | None,
) -> dict[str, Any]:  # fmt: skip
    """The eval-JSON shape of a :class:`TimedPlan`: the path (waypoints, each with the heading through the water of
    the leg it starts and the time it is reached, on the field's clock; lat/lon on georeferenced maps),
    ``metrics.arrival_time_s`` (the field's clock), ``depart_s`` and ``duration_s`` (the passage), and the sea it
    was planned for."""
    pts = plan.points
    headings = np.append(plan.headings, plan.headings[-1] if plan.headings.size else scenario.start[2])
    poses = np.column_stack([pts, headings])
    metrics = path_metrics(grid, poses)
    metrics.update(
        {
            "method": "time-optimal",
            "arrival_time_s": plan.arrival_s if plan.success else None,
            "depart_s": float(plan.times_s[0]) if plan.times_s.size else None,
            "duration_s": plan.arrival_s - float(plan.times_s[0]) if plan.success else None,
            "planning_s": plan.planning_s,
            "reason": plan.reason,
        }
    )
    result = {
        "map": map_name,
        "kind": "plan",
        "method": "time-optimal",
        "goal": [scenario.goal[0], scenario.goal[1]],
        "goal_half": scenario.goal_half,
        "success": plan.success,
        "collision": False,
        "steps": len(pts) - 1,
        "vessels": [
            {"name": "usv", "path": [[float(v) for v in p] for p in poses], "time_s": [float(t) for t in plan.times_s]}
        ],  # fmt: skip
        "metrics": metrics,
        "sea": {"vessel": vessel, "current": current, "wind": wind},
    }
    return add_lat_lon(result, grid)


def lead_in_s(mm: Any, current: Any, speed_mps: float, mpp: float, t0: float) -> float:
    """When the vessel, departing at ``t0``, has left the margin by the leg of a
    :class:`usvnav.planners.clearance.MarginMission` (``t0`` itself where it starts outside it): the time its
    ``inner`` mission departs."""
    if mm.lead_in is None:
        return t0
    (sx, sy), (ex, ey) = mm.lead_in, mm.inner.start[:2]
    return float(leg_times(sx, sy, np.array([ex]), np.array([ey]), t0, current, speed_mps / mpp, mpp)[0])


def with_time_optimal_leads(
    plan: TimedPlan, mm: Any, current: Any, speed_mps: float, mpp: float, t0: float
) -> TimedPlan:
    """``plan`` (of a :class:`usvnav.planners.clearance.MarginMission`'s ``inner`` mission, departing when the
    vessel has left the margin: :func:`lead_in_s`) with the legs out of the margin, from the departure at ``t0``,
    and into the goal, timed by :func:`leg_times`, where the mission has them."""
    if not plan.success:
        return plan
    pts, times, headings = plan.points, plan.times_s, plan.headings
    speed_px = speed_mps / mpp
    if mm.lead_in is not None:
        sx, sy = mm.lead_in
        heading = _leg_heading(np.array([sx, sy]), pts[0], t0, current, speed_px, mpp)
        pts, times = np.vstack([[sx, sy], pts]), np.concatenate([[t0], times])
        headings = np.concatenate([[heading], headings])
    if mm.lead_out is not None:
        end, t_end = pts[-1], float(times[-1])
        gx, gy = mm.lead_out
        last = float(leg_times(end[0], end[1], np.array([gx]), np.array([gy]), t_end, current, speed_px, mpp)[0])
        headings = np.append(headings, _leg_heading(end, np.array([gx, gy]), t_end, current, speed_px, mpp))
        pts, times = np.vstack([pts, [gx, gy]]), np.append(times, last)
    return TimedPlan(pts, times, headings, float(times[-1]), plan.success, plan.reason, plan.planning_s)
