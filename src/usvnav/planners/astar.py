"""The shortest 8-connected grid path (scikit-image's ``MCP_Geometric``: Dijkstra with diagonal steps costing
sqrt 2; an A* search with an admissible heuristic returns a path of the same length; the paper's ref. 3)."""

from __future__ import annotations

import math
import time

import numpy as np

from usvnav.maps.geodesic import blocked_with_margin, geodesic_field
from usvnav.maps.geometry import in_box
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario
from usvnav.planners.common import Plan, geodesic_at, polyline_collides

MANY_ENDS = 2000
"""Goal cells beyond which the search covers the whole grid instead of stopping at the first goal cell."""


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
    # scikit-image checks every end at every step: a large goal area (a margin's fine raster) searches faster whole
    cum, _ = mcp.find_costs([start], ends, find_all_ends=False) if len(ends) <= MANY_ENDS else mcp.find_costs([start])
    reached = [e for e in ends if math.isfinite(cum[e])]
    if not reached:
        return Plan("astar", np.array([[sx, sy]]), False, False, math.nan, time.perf_counter() - t0)
    end = min(reached, key=lambda e: cum[e])
    cells = np.array(mcp.traceback(end), np.float64)
    points = np.concatenate([[[sx, sy]], cells[1:, ::-1] + 0.5])
    collision = polyline_collides(grid, points)
    geodesic = geodesic_at(geodesic_field(grid, scenario, margin), sx, sy)
    return Plan("astar", points, not collision, collision, geodesic, time.perf_counter() - t0)
