"""Classical baselines: fast marching and the 8-connected grid path, under the RL paths' collision test."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from usvnav.maps import OccupancyGrid, Scenario, load_map, named_map, random_map
from usvnav.planners.astar import grid_plan
from usvnav.planners.common import feasibility, plan_json, polyline_collides, resample
from usvnav.planners.fmm import fmm_plan


def length(points):
    return float(np.hypot(*np.diff(points, axis=0).T).sum())


MAPS = [named_map(n) for n in ("empty", "simple", "intermediate", "complex", "dense")] + [
    random_map(k, seed=s) for k, s in ((2, 1), (4, 2), (6, 3), (8, 4))
]
HARBOURS = [load_map(n) for n in ("portsmouth", "plymouth")]


@pytest.mark.parametrize(
    "grid, margin",
    [(g, m) for g in MAPS for m in (2, 10)] + [(g, m) for g in HARBOURS for m in (2, 3)],
    ids=lambda v: v.name if isinstance(v, OccupancyGrid) else str(v),
)
def test_fmm_path_is_geodesic_within_3_percent_and_never_collides(grid, margin):
    # Harbour presets: 2-3 px (30-50 m) margins; their ~30 px entrance is closed by the synthetic maps' 10 px.
    plan = fmm_plan(grid, grid.scenario, margin=margin)
    assert plan.success and not plan.collision
    assert not polyline_collides(grid, plan.points)
    assert length(plan.points) <= 1.03 * plan.geodesic_px
    assert length(plan.points) >= 0.99 * plan.geodesic_px


@pytest.mark.parametrize("grid", MAPS[:5] + HARBOURS, ids=lambda g: g.name)
def test_grid_path_is_collision_free_and_near_geodesic(grid):
    plan = grid_plan(grid, grid.scenario)
    assert plan.success and not plan.collision
    ratio = length(plan.points) / plan.geodesic_px
    assert 0.98 <= ratio <= 1.09  # 8-connected paths are up to ~8% longer than Euclidean geodesics


def test_unreachable_goal_is_a_failed_plan_not_a_crash():
    occ = np.zeros((100, 100), bool)
    occ[:, 50] = True
    g = OccupancyGrid(occ, "wall", Scenario((10.0, 10.0, 0.0), (90.0, 90.0), 5.0))
    for plan in (fmm_plan(g, g.scenario), grid_plan(g, g.scenario)):
        assert not plan.success


def test_feasibility_counts_sharp_turns():
    square = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]])  # one 90 deg corner
    assert feasibility(square, 0.0, 10.0, 60.0) == 1
    assert feasibility(square, 0.0, 10.0, 95.0) == 0
    line = resample(np.array([[0.0, 0.0], [100.0, 0.0]]), 10.0)
    assert len(line) == 11 and feasibility(line, 0.0, 10.0, 10.0) == 0


def test_plan_json_has_the_eval_shape(tmp_path):
    g = named_map("complex")
    result = plan_json(g, g.scenario, fmm_plan(g, g.scenario), "complex", 30.0)
    assert set(result) >= {"map", "goal", "goal_half", "success", "collision", "steps", "vessels", "metrics"}
    path = result["vessels"][0]["path"]
    assert path[0][:2] == [40.0, 460.0]
    m = result["metrics"]
    assert m["ratio_to_geodesic"] == pytest.approx(m["path_length_px"] / m["geodesic_px"])
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "usvnav.cli",
            "plan",
            "astar",
            "--scenario",
            "fig10a",
            "--json",
            str(tmp_path / "a.json"),
            "--plot",
            str(tmp_path / "a.png"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "a.json").read_text())["success"]
    assert (tmp_path / "a.png").is_file()


def test_apf_is_trapped_where_the_obstacle_blocks_the_straight_line_and_arrives_around_a_side_one():
    from usvnav.maps.grid import OccupancyGrid, Scenario
    from usvnav.planners.apf import apf_plan

    occ = np.zeros((200, 200), bool)
    occ[90:110, 90:110] = True  # a square island on the line from start to goal
    grid = OccupancyGrid(occ, "island")
    trapped = apf_plan(grid, Scenario((20.0, 100.0, 0.0), (180.0, 100.0), 8.0))
    assert not trapped.success and not trapped.collision  # the classic local minimum in front of the island
    assert trapped.points[-1][0] < 90.0
    around = apf_plan(grid, Scenario((20.0, 60.0, 0.0), (180.0, 60.0), 8.0))  # the island off to one side
    assert around.success and not around.collision
    length = float(np.hypot(*np.diff(around.points, axis=0).T).sum())
    assert 151.0 < length < 1.1 * 152.0  # 152 px straight to the goal area's edge at x = 172
