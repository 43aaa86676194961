"""Fast marching (scikit-fmm; the paper's ref. 5): the geodesic distance to the goal area is computed on the water
cells (land, optionally inflated by a safety margin, is masked out), and the path is traced back from the start by
gradient descent on that field in 0.5 px steps. The field's value at the start is the geodesic optimum that every
method's path length is compared with. The polyline has passed the exact segment test of
:class:`usvnav.maps.geometry.CollisionRaster` (the same test the RL vessels face)."""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray

from usvnav.maps.geodesic import geodesic_field
from usvnav.maps.geometry import in_box
from usvnav.maps.grid import OccupancyGrid, Scenario
from usvnav.planners.common import Plan, bilinear, geodesic_at, polyline_collides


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
    geodesic = geodesic_at(d, sx, sy)
    pts = [(sx, sy)]
    x, y = sx, sy
    limit = max_len_factor * (geodesic if math.isfinite(geodesic) else grid.width + grid.height)
    length = 0.0
    gxc, gyc = scenario.goal
    value = bilinear(field, x, y)
    while not in_box(np.array(x), np.array(y), gxc, gyc, scenario.goal_half) and length < limit:
        vx, vy = bilinear(grad_x, x, y), bilinear(grad_y, x, y)
        n = math.hypot(vx, vy)
        nx, ny = (x - step_px * vx / n, y - step_px * vy / n) if n > 0 and math.isfinite(n) else (x, y)
        new_value = bilinear(field, nx, ny)
        if not new_value < value - 1e-9:
            # The interpolated gradient can zig-zag in a passage one or two cells wide; step to the centre of
            # the lowest neighbouring cell instead, which strictly descends the field.
            nx, ny = _lowest_neighbour(field, x, y)
            new_value = bilinear(field, nx, ny)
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
