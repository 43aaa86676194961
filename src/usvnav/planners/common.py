"""What every planner shares: the :class:`Plan` a planner returns, the exact collision test of a polyline,
resampling and headings, the kinematic-feasibility count, and the eval-JSON shape of a planned path
(:func:`plan_json`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.evaluation.export import add_lat_lon
from usvnav.evaluation.metrics import path_metrics
from usvnav.maps.geometry import CollisionRaster
from usvnav.maps.grid import OccupancyGrid, Scenario
from usvnav.sea.kinematics import wrap_angle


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


def bilinear(field: NDArray[np.float64], x: float, y: float) -> float:
    """Bilinear interpolation of a cell-centred field at world point (x, y)."""
    fx, fy = x - 0.5, y - 0.5
    ix = int(np.clip(math.floor(fx), 0, field.shape[1] - 2))
    iy = int(np.clip(math.floor(fy), 0, field.shape[0] - 2))
    tx, ty = fx - ix, fy - iy
    f = field[iy : iy + 2, ix : ix + 2]
    return float((f[0, 0] * (1 - tx) + f[0, 1] * tx) * (1 - ty) + (f[1, 0] * (1 - tx) + f[1, 1] * tx) * ty)


def geodesic_at(d: np.ma.MaskedArray, x: float, y: float) -> float:
    """The field at the start: its cell's value plus the offset from the cell centre (first order)."""
    ix, iy = int(x), int(y)
    if np.ma.is_masked(d[iy, ix]):
        return math.inf
    field = np.asarray(d.filled(np.nan), np.float64)
    v = bilinear(field, x, y)
    return float(d[iy, ix]) if not math.isfinite(v) else v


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


SPACING_PX = 2.0
"""A planned path's points are this far apart (px) in its JSON."""


def plan_json(
    grid: OccupancyGrid,
    scenario: Scenario,
    plan: Plan,
    map_name: str,
    speed: float,
    max_turn_deg: float = 60.0,
    spacing_px: float = SPACING_PX,
) -> dict[str, Any]:
    """The eval-JSON shape of ``usvnav eval`` for a planned path (resampled every ``spacing_px`` px, 0: as it is, and
    re-checked with the exact segment test; lat/lon on georeferenced maps), with the comparison metrics of the
    baselines."""
    pts = resample(plan.points, spacing_px) if len(plan.points) > 1 and spacing_px > 0 else plan.points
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
    result = {
        "map": map_name,
        "kind": "plan",
        "method": plan.method,
        "goal": [scenario.goal[0], scenario.goal[1]],
        "goal_half": scenario.goal_half,
        "speed": speed,
        "success": bool(plan.success and not collision),
        "collision": bool(collision),
        "steps": len(pts) - 1,
        "vessels": [{"name": "usv", "path": [[float(v) for v in p] for p in poses]}],
        "metrics": metrics,
    }
    return add_lat_lon(result, grid)
