"""Classical baselines on the same maps, starts and goal areas as the RL policies (the paper's refs. 3 and 5).

* :func:`fmm_plan`: fast marching (scikit-fmm). The geodesic distance to the goal area is computed on the water
  cells (land, optionally inflated by a safety margin, is masked out), and the path is traced back from the start
  by gradient descent on that field in 0.5 px steps. The field's value at the start is the geodesic optimum that
  every method's path length is compared with.
* :func:`grid_plan`: the shortest 8-connected grid path (scikit-image's ``MCP_Geometric``: Dijkstra with
  diagonal steps costing sqrt 2; an A* search with an admissible heuristic returns a path of the same length).

Both return a :class:`Plan` whose polyline has passed the exact segment test of
:class:`usvnav.maps.geometry.CollisionRaster` (the same test the RL vessels face), plus its waypoints resampled
at the vessel's step length for the kinematic-feasibility count.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from usvnav.envs.formation import JOINT_TABLE, N_JOINT, VESSEL_ACTIONS_RAD
from usvnav.envs.kinematics import wrap_angle
from usvnav.envs.shape import pair_distances, range_error
from usvnav.maps.currents import zermelo_uniform
from usvnav.maps.geodesic import blocked_with_margin, geodesic_field
from usvnav.maps.geometry import CollisionRaster, in_box
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario
from usvnav.metrics import path_metrics


@dataclass(frozen=True)
class Plan:
    """A planned path: ``points`` (K, 2) in px from the start into the goal area."""

    method: str
    points: NDArray[np.float64]
    success: bool
    collision: bool
    geodesic_px: float
    """The fast-marching geodesic distance from the start to the goal area through the same (inflated) water."""
    planning_s: float


def _bilinear(field: NDArray[np.float64], x: float, y: float) -> float:
    """Bilinear interpolation of a cell-centred field at world point (x, y)."""
    fx, fy = x - 0.5, y - 0.5
    ix = int(np.clip(math.floor(fx), 0, field.shape[1] - 2))
    iy = int(np.clip(math.floor(fy), 0, field.shape[0] - 2))
    tx, ty = fx - ix, fy - iy
    f = field[iy : iy + 2, ix : ix + 2]
    return float((f[0, 0] * (1 - tx) + f[0, 1] * tx) * (1 - ty) + (f[1, 0] * (1 - tx) + f[1, 1] * tx) * ty)


def fmm_plan(
    grid: OccupancyGrid, scenario: Scenario, margin: int = 2, step_px: float = 0.5, max_len_factor: float = 4.0
) -> Plan:
    """Gradient descent on the fast-marching field from the start into the goal area (see the module docstring).

    ``margin`` (px) inflates land before marching; 2 px keeps the traced polyline off the closed obstacle squares
    the collision test uses, 10 px is the paper's safety square.
    """
    t0 = time.perf_counter()
    d = geodesic_field(grid, scenario, margin)
    big = float(d.max()) + 10.0 * (grid.width + grid.height)
    field = np.asarray(d.filled(big), np.float64)
    grad_y, grad_x = (np.asarray(g, np.float64) for g in np.gradient(field))
    sx, sy = scenario.start[0], scenario.start[1]
    geodesic = _geodesic_at(d, sx, sy)
    pts = [(sx, sy)]
    x, y = sx, sy
    limit = max_len_factor * (geodesic if math.isfinite(geodesic) else grid.width + grid.height)
    length = 0.0
    gxc, gyc = scenario.goal
    value = _bilinear(field, x, y)
    while not in_box(np.array(x), np.array(y), gxc, gyc, scenario.goal_half) and length < limit:
        vx, vy = _bilinear(grad_x, x, y), _bilinear(grad_y, x, y)
        n = math.hypot(vx, vy)
        nx, ny = (x - step_px * vx / n, y - step_px * vy / n) if n > 0 and math.isfinite(n) else (x, y)
        new_value = _bilinear(field, nx, ny)
        if not new_value < value - 1e-9:
            # The interpolated gradient can zig-zag in a passage one or two cells wide; step to the centre of
            # the lowest neighbouring cell instead, which strictly descends the field.
            nx, ny = _lowest_neighbour(field, x, y)
            new_value = _bilinear(field, nx, ny)
            if not new_value < value - 1e-9:
                break
        length += math.hypot(nx - x, ny - y)
        x, y, value = nx, ny, new_value
        pts.append((x, y))
    points = np.array(pts)
    success = bool(in_box(np.array(x), np.array(y), gxc, gyc, scenario.goal_half))
    collision = polyline_collides(grid, points)
    return Plan("fmm", points, success and not collision, collision, geodesic, time.perf_counter() - t0)


def _lowest_neighbour(field: NDArray[np.float64], x: float, y: float) -> tuple[float, float]:
    """Centre of the cell with the lowest field value among the 3 x 3 cells around (x, y)."""
    ix, iy = int(x), int(y)
    y0, y1 = max(iy - 1, 0), min(iy + 2, field.shape[0])
    x0, x1 = max(ix - 1, 0), min(ix + 2, field.shape[1])
    block = field[y0:y1, x0:x1]
    k = int(np.argmin(block))
    by, bx = divmod(k, block.shape[1])
    return x0 + bx + 0.5, y0 + by + 0.5


def _geodesic_at(d: np.ma.MaskedArray, x: float, y: float) -> float:
    """The field at the start: its cell's value plus the offset from the cell centre (first order)."""
    ix, iy = int(x), int(y)
    if np.ma.is_masked(d[iy, ix]):
        return math.inf
    field = np.asarray(d.filled(np.nan), np.float64)
    v = _bilinear(field, x, y)
    return float(d[iy, ix]) if not math.isfinite(v) else v


def grid_plan(grid: OccupancyGrid, scenario: Scenario, margin: int = 2) -> Plan:
    """Shortest 8-connected cell path (scikit-image ``MCP_Geometric``) from the start cell to the goal area."""
    from skimage.graph import MCP_Geometric

    t0 = time.perf_counter()
    blocked = blocked_with_margin(grid, margin)
    costs = np.where(blocked, np.inf, 1.0)
    sx, sy = scenario.start[0], scenario.start[1]
    start = (int(sy), int(sx))
    if blocked[start]:
        raise MapError(f"start ({sx:g}, {sy:g}) is within the {margin} px planning margin of land")
    gx, gy = scenario.goal
    h = scenario.goal_half
    yy, xx = np.nonzero(~blocked)
    inside = in_box(xx.astype(np.float64) + 0.5, yy.astype(np.float64) + 0.5, gx, gy, h)
    ends = list(zip(yy[inside].tolist(), xx[inside].tolist()))
    mcp = MCP_Geometric(costs, fully_connected=True)
    cum, _ = mcp.find_costs([start], ends, find_all_ends=False)
    reached = [e for e in ends if math.isfinite(cum[e])]
    if not reached:
        return Plan("astar", np.array([[sx, sy]]), False, False, math.nan, time.perf_counter() - t0)
    end = min(reached, key=lambda e: cum[e])
    cells = np.array(mcp.traceback(end), np.float64)
    points = np.concatenate([[[sx, sy]], cells[1:, ::-1] + 0.5])
    collision = polyline_collides(grid, points)
    geodesic = _geodesic_at(geodesic_field(grid, scenario, margin), sx, sy)
    return Plan("astar", points, not collision, collision, geodesic, time.perf_counter() - t0)


def apf_plan(
    grid: OccupancyGrid,
    scenario: Scenario,
    margin: int = 2,
    step_px: float = 1.0,
    influence_px: float = 25.0,
    repulsion: float = 2000.0,
    max_len_factor: float = 4.0,
    stall_steps: int = 200,
) -> Plan:
    """The artificial potential field of the paper's ref. 4 (Khatib 1986): follow the force of ``U = |p - g| +
    repulsion / 2 * (1 / d - 1 / d0)^2`` (the second term for ``d < d0``; ``d`` the distance to land grown by
    ``margin``, ``d0`` = ``influence_px``) in steps of ``step_px``: unit attraction to the goal plus the
    obstacles' push. It stops in the goal area, when trapped (the last ``stall_steps`` steps moved it less than
    ``stall_steps * step_px / 10``: a local minimum or an oscillation) or after ``max_len_factor`` times the
    geodesic. Local minima in bays and behind islands are what it is known for, and what a learned planner should
    beat."""
    t0 = time.perf_counter()
    blocked = blocked_with_margin(grid, margin)
    dist = np.asarray(ndimage.distance_transform_edt(~blocked), np.float64)
    gy_d, gx_d = (np.asarray(g, np.float64) for g in np.gradient(dist))
    gx, gy = scenario.goal
    geodesic = _geodesic_at(geodesic_field(grid, scenario, margin), scenario.start[0], scenario.start[1])
    limit = max_len_factor * (geodesic if math.isfinite(geodesic) else grid.width + grid.height)
    x, y = scenario.start[0], scenario.start[1]
    pts, length = [(x, y)], 0.0
    while not in_box(np.array(x), np.array(y), gx, gy, scenario.goal_half) and length < limit:
        ax, ay = gx - x, gy - y
        norm = math.hypot(ax, ay) or 1.0
        fx, fy = ax / norm, ay / norm
        dd = max(_bilinear(dist, x, y), 1e-3)
        if dd < influence_px:
            push = repulsion * (1.0 / dd - 1.0 / influence_px) / dd**2
            fx, fy = fx + push * _bilinear(gx_d, x, y), fy + push * _bilinear(gy_d, x, y)
        f = math.hypot(fx, fy)
        if f == 0.0 or not math.isfinite(f):
            break
        x, y = x + step_px * fx / f, y + step_px * fy / f
        length += step_px
        pts.append((x, y))
        if len(pts) > stall_steps:
            px, py = pts[-1 - stall_steps]
            if math.hypot(x - px, y - py) < stall_steps * step_px / 10:
                break  # trapped: a local minimum of the field, or an oscillation about one
    points = np.array(pts)
    success = bool(in_box(np.array(x), np.array(y), gx, gy, scenario.goal_half))
    collision = polyline_collides(grid, points)
    return Plan("apf", points, success and not collision, collision, geodesic, time.perf_counter() - t0)


def polyline_collides(grid: OccupancyGrid, points: NDArray[np.float64]) -> bool:
    """The exact segment test of the environments, on every segment of the polyline."""
    r = CollisionRaster.build(grid)
    if len(points) < 2:
        return bool(r.point_blocked(points[:, 0], points[:, 1]).any())
    return bool(r.segment_blocked(points[:-1, 0], points[:-1, 1], points[1:, 0], points[1:, 1]).any())


def resample(points: NDArray[np.float64], spacing: float) -> NDArray[np.float64]:
    """Points every ``spacing`` px of arc length along the polyline (first and last kept)."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] == 0.0:
        return points[:1]
    targets = np.append(np.arange(0.0, s[-1], spacing), s[-1])
    return np.stack([np.interp(targets, s, points[:, 0]), np.interp(targets, s, points[:, 1])], axis=1)


def with_headings(points: NDArray[np.float64], start_heading: float) -> NDArray[np.float64]:
    """(K, 3) poses: each point with the heading of the segment that reached it (the start keeps its own)."""
    d = np.diff(points, axis=0)
    phi = np.concatenate([[start_heading], np.arctan2(d[:, 1], d[:, 0])])
    return np.column_stack([points, phi])


def feasibility(points: NDArray[np.float64], start_heading: float, step_px: float, max_turn_deg: float) -> int:
    """Heading changes above ``max_turn_deg`` when the path is flown in steps of ``step_px`` (0 = flyable)."""
    poses = with_headings(resample(points, step_px), start_heading)
    turns = np.degrees(np.abs(wrap_angle(np.diff(poses[:, 2]))))
    return int((turns > max_turn_deg + 1e-9).sum())


def plan_json(
    grid: OccupancyGrid,
    scenario: Scenario,
    plan: Plan,
    map_name: str,
    speed: float,
    max_turn_deg: float = 60.0,
    spacing_px: float = 2.0,
) -> dict[str, Any]:
    """The eval-JSON shape of ``usvnav eval`` for a planned path (resampled every ``spacing_px`` px and
    re-checked with the exact segment test), with the comparison metrics of the baselines."""
    pts = resample(plan.points, spacing_px) if len(plan.points) > 1 else plan.points
    collision = polyline_collides(grid, pts)
    poses = with_headings(pts, scenario.start[2])
    metrics = path_metrics(grid, poses)
    length = metrics["path_length_px"]
    metrics.update(
        {
            "method": plan.method,
            "geodesic_px": plan.geodesic_px,
            "ratio_to_geodesic": length / plan.geodesic_px if plan.geodesic_px > 0 else float("nan"),
            "planning_s": plan.planning_s,
            "step_px": speed,
            "max_turn_deg_allowed": max_turn_deg,
            "infeasible_turns": feasibility(pts, scenario.start[2], speed, max_turn_deg),
        }
    )
    return {
        "map": map_name,
        "kind": "plan",
        "goal": [scenario.goal[0], scenario.goal[1]],
        "goal_half": scenario.goal_half,
        "speed": speed,
        "success": bool(plan.success and not collision),
        "collision": bool(collision),
        "steps": len(pts) - 1,
        "vessels": [{"name": "usv", "path": [[float(v) for v in p] for p in poses]}],
        "metrics": metrics,
    }


# ------------------------------------------------------------------------------------- time-optimal under currents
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


def _lattice_edges(raster: CollisionRaster, free: NDArray[np.bool_], radius: int) -> tuple[NDArray[np.int64], NDArray]:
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
    radius: int = ZERMELO_RADIUS, horizon_s: float | None = None,
) -> TimedPlan:  # fmt: skip
    """The fastest route from the start into the goal area for a vessel of ``speed_mps`` through the water in
    ``current`` (a :class:`usvnav.maps.currents.CurrentField` or None), departing at ``t0`` s: Zermelo's
    navigation problem on the map.

    A time-dependent Dijkstra search on the lattice of water cell centres (land grown by ``margin`` px; every
    move of the :data:`ZERMELO_RADIUS` stencil whose segment the exact raster test finds clear), each move's
    time from the ground speed the current at its midpoint allows at the time it is reached (time-varying fields
    are sampled every :data:`CURRENT_SLICE_S` s up to ``horizon_s``, default 12.42 h, and interpolated). Then the
    lattice route is pulled straight: from each waypoint, the farthest later one reachable along a clear straight
    leg at most :data:`PULL_TOLERANCE` slower than the lattice route between them (:func:`leg_times`). In a
    uniform current on open water the result is the analytic straight-line solution (:func:`zermelo_uniform`;
    tested).
    """
    from usvnav.maps.currents import M2_PERIOD_S

    tick = time.perf_counter()
    mpp = grid.metres_per_px
    speed_px = speed_mps / mpp
    free = ~blocked_with_margin(grid, margin)
    raster = CollisionRaster.grown(grid, margin) if margin > 0 else CollisionRaster.build(grid, 0)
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
        return failed(f"the start is within {margin} px of land")
    if not goal.any():
        return failed(f"the goal area has no water {margin} px from land")
    if current is None or current.stationary:
        times = np.array([t0])
    else:
        horizon = M2_PERIOD_S if horizon_s is None else horizon_s
        times = t0 + np.arange(0.0, horizon + CURRENT_SLICE_S, CURRENT_SLICE_S)
    if current is None:
        cu = cv = np.zeros((1, grid.height, grid.width))
    else:
        samples = [current.sample_grid(grid, float(t)) for t in times]
        cu = np.stack([s[0] for s in samples]) / mpp
        cv = np.stack([s[1] for s in samples]) / mpp
    if not _KERNEL:
        _KERNEL.append(_search_kernel())
    best, parent, end = _KERNEL[0](
        clear, offsets, np.ascontiguousarray(cu), np.ascontiguousarray(cv), CURRENT_SLICE_S, float(t0),
        float(speed_px), siy * grid.width + six, goal,
    )  # fmt: skip
    if end < 0:
        return failed("no route: the goal area cannot be reached (land, or a current faster than the vessel)")
    nodes = [int(end)]
    while parent[nodes[-1]] >= 0:
        nodes.append(int(parent[nodes[-1]]))
    nodes.reverse()
    pts = np.array([[n % grid.width + 0.5, n // grid.width + 0.5] for n in nodes])
    lattice_t = best[np.array(nodes)]
    if math.hypot(pts[0, 0] - sx, pts[0, 1] - sy) > 1e-9:  # from the start itself to its cell's centre
        pts = np.vstack([[sx, sy], pts])
        first = leg_times(sx, sy, pts[1:2, 0], pts[1:2, 1], t0, current, speed_px, mpp)[0]
        lattice_t = np.concatenate([[t0], lattice_t + (first - t0)])
    pts, t_pts = _pull_straight(pts, lattice_t, raster, current, speed_px, mpp)
    headings = np.array(
        [_leg_heading(pts[i], pts[i + 1], t_pts[i], current, speed_px, mpp) for i in range(len(pts) - 1)]
    )
    return TimedPlan(pts, t_pts, headings, float(t_pts[-1]), True, "", time.perf_counter() - tick)


def _pull_straight(
    pts: NDArray[np.float64], times: NDArray[np.float64], raster: CollisionRaster, current: Any, speed_px: float,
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
    the leg it starts and the time it is reached), ``metrics.arrival_time_s`` and the sea it was planned for."""
    pts = plan.points
    headings = np.append(plan.headings, plan.headings[-1] if plan.headings.size else scenario.start[2])
    poses = np.column_stack([pts, headings])
    metrics = path_metrics(grid, poses)
    metrics.update(
        {
            "method": "time-optimal",
            "arrival_time_s": plan.arrival_s if plan.success else None,
            "planning_s": plan.planning_s,
            "reason": plan.reason,
        }
    )
    return {
        "map": map_name,
        "kind": "plan",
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


# -------------------------------------------------------------------------------------------- sailing a route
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
    :class:`usvnav.rollout.MissionRollouts` (with the poses of every step)."""
    from usvnav.rollout import EpisodeTally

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
