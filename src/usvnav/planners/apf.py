"""The artificial potential field (the paper's ref. 4): attraction to the goal, repulsion from land within an
influence distance, followed in small steps."""

from __future__ import annotations

import math
import time

import numpy as np
from scipy import ndimage

from usvnav.maps.geodesic import blocked_with_margin, geodesic_field
from usvnav.maps.geometry import in_box
from usvnav.maps.grid import OccupancyGrid, Scenario
from usvnav.planners.common import Plan, bilinear, geodesic_at, polyline_collides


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
    geodesic = geodesic_at(geodesic_field(grid, scenario, margin), scenario.start[0], scenario.start[1])
    limit = max_len_factor * (geodesic if math.isfinite(geodesic) else grid.width + grid.height)
    x, y = scenario.start[0], scenario.start[1]
    pts, length = [(x, y)], 0.0
    while not in_box(np.array(x), np.array(y), gx, gy, scenario.goal_half) and length < limit:
        ax, ay = gx - x, gy - y
        norm = math.hypot(ax, ay) or 1.0
        fx, fy = ax / norm, ay / norm
        dd = max(bilinear(dist, x, y), 1e-3)
        if dd < influence_px:
            push = repulsion * (1.0 / dd - 1.0 / influence_px) / dd**2
            fx, fy = fx + push * bilinear(gx_d, x, y), fy + push * bilinear(gy_d, x, y)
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
