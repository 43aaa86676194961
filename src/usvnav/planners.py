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

from usvnav.envs.kinematics import wrap_angle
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
