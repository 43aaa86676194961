"""Training on a user's own map: a file with or without a sidecar, the mission on the command line, a numpy
array for Gymnasium, and starts that cannot be sailed refused (issue: "Your own map")."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

from cli_helpers import one_line, run_cli
from usvnav.cli import main
from usvnav.maps import load_map, named_map, save_npy
from usvnav.maps.grid import OccupancyGrid
from usvnav.training.runs import load_config


def test_an_exported_named_map_loads_back_with_its_mission(tmp_path):
    """``maps show --png/--npy`` writes the mission in a sidecar, so the files are the same map with the same
    start and goal (the PNG and the .npy alike)."""
    assert main(["maps", "show", "complex", "--png", str(tmp_path / "c.png"), "--npy", str(tmp_path / "d.npy")]) == 0
    ref = named_map("complex")
    for f in ("c.png", "d.npy"):
        grid = load_map(tmp_path / f)
        np.testing.assert_array_equal(grid.occ, ref.occ)
        assert grid.scenario == ref.scenario and grid.georef is None and grid.metres_per_px == 1.0


def test_train_on_an_exported_map_unchanged(tmp_path):
    assert main(["maps", "show", "simple", "--png", str(tmp_path / "s.png")]) == 0
    run = tmp_path / "run"
    r = run_cli("train", "single", "--map", str(tmp_path / "s.png"), "--episodes", "40", "--quiet", "--out", str(run))
    assert r.returncode == 0, r.stderr
    ev = json.loads((run / "eval.json").read_text())
    start = named_map("simple").scenario.start
    assert ev["vessels"][0]["path"][0][:2] == [start[0], start[1]]


def test_the_mission_from_the_command_line_is_the_runs_mission(tmp_path):
    """A bare .npy (no sidecar) with ``--start X Y HEADING_DEG --goal X Y --goal-half PX``: the run's config
    keeps the mission, and eval replays it from there."""
    occ = np.zeros((200, 200), bool)
    occ[80:120, 60:140] = True  # an island between start and goal
    save_npy(OccupancyGrid(occ, "island"), tmp_path / "island.npy")
    assert not (tmp_path / "island.json").exists()  # a bare grid has no sidecar
    run = tmp_path / "run"
    r = run_cli(
        "train", "single", "--map", str(tmp_path / "island.npy"), "--start", "100", "30", "90", "--goal", "100",
        "170", "--goal-half", "12", "--speed", "20", "--episodes", "30", "--quiet", "--out", str(run),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    cfg = load_config(run)
    assert (cfg.start, cfg.goal, cfg.goal_area_half) == ((100.0, 30.0, 90.0), (100.0, 170.0), 12.0)
    grid = cfg.load_grid()
    assert grid.scenario.start == (100.0, 30.0, math.pi / 2) and grid.scenario.goal_half == 12.0
    ev = json.loads((run / "eval.json").read_text())
    assert ev["vessels"][0]["path"][0][:2] == [100.0, 30.0] and ev["goal"] == [100.0, 170.0]
    assert ev["goal_half"] == 12.0


def test_a_map_without_a_mission_names_the_flags(tmp_path):
    save_npy(OccupancyGrid(np.zeros((100, 100), bool), "open"), tmp_path / "open.npy")
    out = tmp_path / "run"
    line = one_line(run_cli("train", "single", "--map", str(tmp_path / "open.npy"), "--out", str(out)))
    assert "--start X Y HEADING_DEG" in line and "--goal X Y" in line
    line = one_line(run_cli("train", "single", "--map", str(tmp_path / "open.npy"), "--start", "5", "5", "0",
                            "--out", str(out)))  # fmt: skip
    assert "--goal" in line
    assert not out.exists()


@pytest.mark.parametrize(
    "start, why",
    [
        (("0", "50", "0"), "the map's edge"),  # on the edge: the off-map square touches it
        (("40", "50", "0"), "a block's edge"),  # x = 40.0 is the right edge of the land cells 30..39
        (("35.5", "50", "0"), "inside land"),
    ],
)
def test_a_start_touching_land_is_refused_before_training(tmp_path, start, why):
    occ = np.zeros((100, 100), bool)
    occ[40:60, 30:40] = True
    save_npy(OccupancyGrid(occ, "block"), tmp_path / "block.npy")
    out = tmp_path / "run"
    r = run_cli("train", "single", "--map", str(tmp_path / "block.npy"), "--start", *start, "--goal", "80", "50",
                "--out", str(out))  # fmt: skip
    assert "on land or touches land" in one_line(r), why
    assert not out.exists()


def test_the_generalist_has_no_map_mission_flags(tmp_path):
    r = run_cli("train", "generalist", "--start", "1", "2", "3", "--out", str(tmp_path / "g"))
    assert r.returncode == 2 and "--start" in r.stderr


def test_gymnasium_takes_a_numpy_grid():
    occ = np.zeros((120, 120), bool)
    occ[50:70, 50:70] = True
    env = gym.make("usvnav/SingleUSV-v0", map=occ, start=(10.0, 60.0, 0.0), goal=(110.0, 60.0), speed=10)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    _, _, terminated, _, _ = env.step(6)  # straight on, in open water
    assert not terminated
    with pytest.raises(ValueError, match="no default scenario"):
        gym.make("usvnav/SingleUSV-v0", map=occ)
    with pytest.raises(Exception, match="all land"):
        gym.make("usvnav/SingleUSV-v0", map=np.ones((10, 10), bool), start=(1.0, 1.0, 0.0), goal=(5.0, 5.0))


def test_export_csv_of_a_map_without_a_georeference_has_no_empty_or_false_columns(tmp_path):
    from usvnav.evaluation.export import path_csv

    result = {"vessels": [{"name": "usv", "path": [[1.0, 2.0, 0.5], [3.0, 4.0, 0.25]]}]}
    rows = path_csv(result, 1.0).splitlines()
    assert rows[0] == "vessel,point,x_px,y_px,phi_rad,step,cmd_heading_deg,cmd_course_deg,cmd_turn_deg"
    assert rows[2] == "usv,1,3.000,4.000,0.250000,1,,,"
    scaled = path_csv(result, 2.0).splitlines()  # a scale but no georeference: metres, no lat/lon
    assert scaled[0].startswith("vessel,point,x_px,y_px,phi_rad,x_m,y_m,step") and ",2.00,4.00," in scaled[1]


def test_export_csv_gives_the_autopilot_the_heading_of_every_step_with_its_time():
    import csv
    import io
    import math

    from usvnav.evaluation.export import path_csv

    # East 10 px, then north 10 px (a 90 deg turn to port), then 45 deg to starboard; 5 m/px at 2 m/s.
    path = [
        [0.0, 0.0, 0.0],
        [10.0, 0.0, 0.0],
        [10.0, 10.0, math.pi / 2],
        [10 + 5 * 2**0.5, 10 + 5 * 2**0.5, math.pi / 4],
    ]
    rows = list(csv.DictReader(io.StringIO(path_csv({"vessels": [{"name": "usv", "path": path}]}, 5.0, 2.0))))
    assert [r["cmd_heading_deg"] for r in rows] == ["0.000", "90.000", "45.000", ""]
    assert [r["cmd_course_deg"] for r in rows] == ["90.000", "0.000", "45.000", ""]  # clockwise from north
    assert [r["cmd_turn_deg"] for r in rows] == ["0.000", "90.000", "-45.000", ""]
    assert [r["time_s"] for r in rows] == ["0.00", "25.00", "50.00", "75.00"]  # 50 m legs at 2 m/s
    assert {r["cmd_speed_mps"] for r in rows[:-1]} == {"2"} and rows[-1]["step"] == "3"
