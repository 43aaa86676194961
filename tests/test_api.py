"""The public Python API (usvnav.plan, load_map, load_policy, train, Run, Route) and the package's front door:
what ``import usvnav`` costs and exposes, and the Gymnasium ids it registers."""

from __future__ import annotations

import csv
import io
import json
import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import usvnav
from usvnav.maps import MapError


def test_the_package_exposes_the_api_lazily():
    names = {"plan", "load_map", "load_policy", "train", "train_config", "Route", "Run", "Policy", "LatLon"}
    assert names <= set(dir(usvnav)) and names <= set(usvnav.__all__)
    code = (
        "import sys, usvnav; heavy = [m for m in ('torch', 'usvnav.envs', 'usvnav.api', 'scipy', 'numba', "
        "'matplotlib') if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"  # registering the envs imports gymnasium only
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        usvnav.nope  # noqa: B018


def test_plan_poole_with_the_shipped_policy_in_metres_and_lat_lon():
    route = usvnav.plan("poole")
    grid = usvnav.load_map("poole")
    assert route.success and route.outcome == "success" and route.method == "rl"
    assert route.length_m == pytest.approx(route.length_px * grid.metres_per_px)
    assert route.min_clearance_m == pytest.approx(route.min_clearance_px * grid.metres_per_px)
    path = route.path_px
    assert path.shape == (route.steps + 1, 3) and route.lat_lon.shape == (route.steps + 1, 2)
    assert route.length_px == pytest.approx(np.hypot(*np.diff(path[:, :2], axis=0).T).sum())
    assert 50.6 < route.lat_lon[:, 0].min() and route.lat_lon[:, 0].max() < 50.8  # Poole Harbour
    # timed at the Otter's 3 m/s by default, from departure
    assert route.times_s == pytest.approx(np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path[:, :2], axis=0).T))])
                                          * grid.metres_per_px / 3.0)  # fmt: skip
    assert route.margin["clearance_m"] == pytest.approx(25.0) and route.margin["clearance_kept_m"] >= 25.0
    assert route.summary().startswith("rl on poole: success in ")


def test_plan_in_lat_lon_faces_the_goal_without_a_bearing():
    grid = usvnav.load_map("poole")
    lat, lon = usvnav.plan("poole", method="fmm").lat_lon[[0, -1]]
    route = usvnav.plan(grid, usvnav.LatLon(*lat), usvnav.LatLon(*lon), method="fmm")
    (x, y, phi), (gx, gy) = route.mission.start, route.mission.goal
    assert math.isclose(phi, math.atan2(gy - y, gx - x), abs_tol=1e-9)
    assert route.lat_lon[0] == pytest.approx(lat, abs=1e-6)
    with pytest.raises(MapError, match="both in px or both as LatLon"):
        usvnav.plan(grid, usvnav.LatLon(*lat), (100.0, 100.0), method="fmm")
    with pytest.raises(MapError, match="is outside map 'poole' .*; latitude and longitude swapped"):
        usvnav.plan(grid, usvnav.LatLon(lat[1], lat[0]), usvnav.LatLon(*lon), method="fmm")
    with pytest.raises(MapError, match="is not a WGS84 position"):
        usvnav.plan(grid, usvnav.LatLon(95.0, lat[1]), usvnav.LatLon(*lon), method="fmm")


def test_route_exports(tmp_path):
    route = usvnav.plan("poole", method="fmm")
    text = route.to_qgc_wpl(tmp_path / "r.waypoints", speed_mps=2.0)
    assert (tmp_path / "r.waypoints").read_text() == text
    lines = text.splitlines()
    assert lines[0] == "QGC WPL 110" and len(lines) == 1 + len(route.lat_lon) + 1  # home, speed, waypoints
    home = lines[1].split("\t")
    assert float(home[8]) == pytest.approx(route.lat_lon[0, 0]) and float(home[9]) == pytest.approx(route.lat_lon[0, 1])
    doc = route.to_geojson(tmp_path / "r.geojson")
    coords = doc["features"][0]["geometry"]["coordinates"]
    assert coords[0] == pytest.approx([route.lat_lon[0, 1], route.lat_lon[0, 0]])  # GeoJSON is lon, lat
    assert json.loads((tmp_path / "r.geojson").read_text()) == doc
    rows = list(csv.DictReader(io.StringIO(route.to_csv(speed_mps=2.0))))
    assert len(rows) == len(route.path_px) and float(rows[-1]["time_s"]) == pytest.approx(route.length_m / 2.0, 0.01)
    assert route.to_json(tmp_path / "r.json") == json.loads((tmp_path / "r.json").read_text())
    assert route.plot(tmp_path / "r.png").stat().st_size > 10_000


def test_a_map_without_a_scale_has_no_metres_and_no_mission_file():
    route = usvnav.plan("simple", method="astar")
    assert route.success and route.length_m is None and route.min_clearance_m is None and route.lat_lon is None
    with pytest.raises(MapError, match="not georeferenced"):
        route.to_qgc_wpl()
    with pytest.raises(MapError, match="scale in metres"):
        route.to_csv(speed_mps=2.0)


def test_a_scenario_name_sets_the_map_and_the_speed():
    route = usvnav.plan("fig10d", method="fmm")
    assert route.result["map"] == "complex" and route.result["speed"] == 50.0


def test_options_a_method_does_not_use_are_refused():
    with pytest.raises(ValueError, match="fmm planning does not use lookahead"):
        usvnav.plan("simple", method="fmm", lookahead=3)
    with pytest.raises(ValueError, match="rl planning does not use current, depart_h"):
        usvnav.plan("simple", depart_h=4, current="uniform:1,90")
    with pytest.raises(ValueError, match="time-optimal planning does not use speed_mps .*its own speed"):
        usvnav.plan("portsmouth", method="time-optimal", speed_mps=2.0)
    with pytest.raises(ValueError, match="method must be one of"):
        usvnav.plan("simple", method="dijkstra")


def test_time_optimal_route_has_times_and_lat_lon():
    route = usvnav.plan("portsmouth", method="time-optimal", current="tidal:2.5,ebb")
    times = route.times_s
    assert route.success and times is not None and len(times) == len(route.path_px) and np.all(np.diff(times) > 0)
    assert route.lat_lon is not None and times[-1] == pytest.approx(route.metrics["arrival_time_s"])
    assert route.summary().startswith("time-optimal: arrives after ")


def test_load_policy_predicts_as_stable_baselines3_does():
    policy = usvnav.load_policy()
    assert isinstance(policy, usvnav.Policy) and policy.config.kind == "generalist"
    obs = np.zeros((4, policy.obs_dim), np.float32)
    batch, state = policy.predict(obs)
    one, _ = policy.predict(obs[0])
    assert state is None and batch.shape == (4,) and int(one) == int(batch[0])
    mask = np.zeros((1, policy.n_actions), bool)
    mask[0, 5] = True
    assert policy.predict(obs[:1], mask=mask)[0][0] == 5
    with pytest.raises(ValueError, match="greedy policy only"):
        policy.predict(obs, deterministic=False)


def test_train_then_load_the_run(tmp_path):
    run = usvnav.train("single", tmp_path / "run", scenario="fig10a", episodes=300, seed=1)
    assert run.summary is not None and run.summary["episodes"] <= 300 and run.evaluation is not None
    again = usvnav.Run.load(tmp_path / "run")
    assert again.config == run.config == usvnav.train_config("single", "fig10a", episodes=300, seed=1)
    assert again.evaluate()["steps"] == run.evaluation["steps"]  # the same greedy rollout
    assert len(again.metrics["episode"]) == again.summary["episodes"]
    assert again.policy.obs_dim == again.config.env.obs_dim
    with pytest.raises(FileExistsError, match="already holds a run"):
        usvnav.train("single", tmp_path / "run", scenario="fig10a", episodes=300)


def test_the_generalist_is_a_gymnasium_id():
    env = gym.make("usvnav/Generalist-v0", map="poole")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    vec = gym.make_vec("usvnav/Generalist-v0", num_envs=4, vectorization_mode="vector_entry_point", map="poole")
    obs, _ = vec.reset(seed=0)
    assert obs.shape[0] == 4
    vec.close()


@pytest.mark.slow
def test_the_generalist_id_builds_its_training_distribution_by_default():
    # gym.make with no arguments: the 192 generated maps of `usvnav train generalist` (the slow part: their
    # rasters and geodesic fields), then Gymnasium's own checks.
    env = gym.make("usvnav/Generalist-v0")
    check_env(env.unwrapped, skip_render_check=True)
    assert len(env.unwrapped.core.maps) == 192


def test_a_route_that_does_not_arrive_is_no_mission():
    route = usvnav.plan("poole", method="apf")  # the potential field stalls in Poole's channels
    assert not route.success and route.outcome == "no path" and route.summary() == "apf on poole: no path"
    with pytest.raises(MapError, match="does not arrive .*no mission to hand to a vehicle"):
        route.to_qgc_wpl()
    ok = usvnav.plan("poole", method="fmm")
    with pytest.raises(MapError, match="positive number of m/s"):
        ok.to_qgc_wpl(speed_mps=-2.0)


def test_a_later_departure_keeps_times_from_departure():
    now = usvnav.plan("portsmouth", method="time-optimal")
    later = usvnav.plan("portsmouth", method="time-optimal", depart_h=3)  # calm water: the same passage
    m = later.metrics
    assert later.times_s[0] == 0.0 and later.times_s[-1] == pytest.approx(now.times_s[-1])
    assert m["depart_s"] == 3 * 3600.0 and m["arrival_time_s"] - m["depart_s"] == pytest.approx(m["duration_s"])
    assert later.summary().startswith(f"time-optimal: arrives after {now.times_s[-1] / 60:.1f} min")
    rows = list(csv.DictReader(io.StringIO(later.to_csv())))  # the planner's own times, from departure
    assert [float(r["time_s"]) for r in rows] == pytest.approx(list(later.times_s), abs=0.01)
    with pytest.raises(ValueError, match="does not use speed"):
        usvnav.plan("portsmouth", method="time-optimal", speed=5)


def test_maps_and_settings_are_refused_or_applied_never_ignored(tmp_path):
    with pytest.raises(MapError, match="apply to a chart file of land polygons only"):
        usvnav.load_map("poole", size=100)
    route = usvnav.plan(np.zeros((100, 100), bool), (10.0, 10.0, 0.0), (80.0, 80.0), method="fmm")
    assert route.success and route.grid.name == "array"
    cfg = usvnav.train_config("single", "fig10a")
    run = usvnav.train(cfg, tmp_path / "r", episodes=40, seed=3)
    assert (run.config.episodes, run.config.seed) == (40, 3) and run.summary["episodes"] <= 40
    with pytest.raises(ValueError, match="already resolved"):
        usvnav.train(cfg, tmp_path / "r2", scenario="fig10a")
    assert usvnav.envs.make_core.__name__ == "make_core" and "envs" in dir(usvnav) and "Any" not in dir(usvnav)
