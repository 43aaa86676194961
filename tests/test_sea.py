"""The sea (issue 16): current fields, the vessel models, the physics under a current, the time-optimal planner."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvnav.envs.single import SingleUSVConfig, SingleUSVCore
from usvnav.maps import OccupancyGrid, Scenario, load_map, named_map
from usvnav.planners.time_optimal import time_optimal_plan
from usvnav.sea.currents import (
    M2_PERIOD_S,
    CurrentError,
    RankineVortices,
    TidalStream,
    Uniform,
    load_gridded,
    parse_current,
    zermelo_uniform,
)
from usvnav.sea.kinematics import advance
from usvnav.sea.vessel import VESSELS, sail


def _channel(widths: list[tuple[int, int]], height: int = 60) -> OccupancyGrid:
    """Land everywhere but a south-north channel whose rows ``[y0, y1)`` have the given half-open x-range; the
    channel meets the south and north edges (two open boundaries)."""
    occ = np.ones((height, 40), bool)
    for iy in range(height):
        lo, hi = widths[0] if iy < height // 2 else widths[1]
        occ[iy, lo:hi] = False
    return OccupancyGrid(occ, "channel")


# ---------------------------------------------------------------------------------------------------- fields
def test_uniform_field_points_where_the_nautical_direction_says():
    east = Uniform(2.0, 90.0).velocity(np.zeros(3), np.zeros(3))
    north = Uniform(2.0, 0.0).velocity(np.zeros(1), np.zeros(1))
    assert np.allclose(east[0], 2.0) and np.allclose(east[1], 0.0, atol=1e-12)
    assert np.allclose(north[0], 0.0, atol=1e-12) and np.allclose(north[1], 2.0)


def test_rankine_vortex_against_its_formula():
    f = RankineVortices(((50.0, 50.0),), (10.0,), (1.5,), (1,))
    for r in (2.0, 5.0, 10.0, 20.0, 40.0):
        u, v = f.velocity(np.array([50.0 + r]), np.array([50.0]))  # east of the centre: anticlockwise = north
        expected = 1.5 * r / 10.0 if r <= 10.0 else 1.5 * 10.0 / r
        assert abs(float(u[0])) < 1e-12 and float(v[0]) == pytest.approx(expected)
    # incompressible: the numeric divergence vanishes away from the core's edge
    x, y, h = np.array([30.0, 70.0, 55.0]), np.array([45.0, 60.0, 52.0]), 1e-4
    du = f.velocity(x + h, y)[0] - f.velocity(x - h, y)[0]
    dv = f.velocity(x, y + h)[1] - f.velocity(x, y - h)[1]
    assert np.abs((du + dv) / (2 * h)).max() < 1e-6


def test_vortices_are_drawn_from_their_seed():
    grid = named_map("complex")
    a, b = parse_current("vortices:6,3", grid), parse_current("vortices:6,3", grid)
    c = parse_current("vortices:6,4", grid)
    assert a == b and a != c
    assert all(not grid.occ[int(cy), int(cx)] for cx, cy in a.centres)  # type: ignore[union-attr]


def test_tidal_stream_in_a_straight_channel_is_uniform_at_the_peak():
    f = TidalStream(_channel([(10, 20), (10, 20)]), peak=2.0)
    u, v = f.sample_grid(f_grid := _channel([(10, 20), (10, 20)]))
    water = ~f_grid.occ
    assert np.allclose(v[water], 2.0, rtol=1e-6) and np.allclose(u[water], 0.0, atol=1e-9)


def test_tidal_stream_obeys_continuity_in_a_narrowing_channel():
    grid = _channel([(5, 35), (15, 25)])  # 30 px wide in the south, 10 px in the north
    f = TidalStream(grid, peak=1.5)
    _, v = f.sample_grid(grid)
    south, north = v[5, 5:35], v[55, 15:25]
    assert north.mean() == pytest.approx(1.5, rel=0.02)  # the narrowest passage carries the peak
    assert (south * 1.0).sum() == pytest.approx((north * 1.0).sum(), rel=1e-6)  # the same flux
    assert south.mean() == pytest.approx(0.5, rel=0.02)


def test_portsmouth_tidal_stream_is_divergence_free_with_no_flow_through_land_and_its_peak_in_the_entrance():
    grid = load_map("portsmouth")
    f = parse_current("tidal:2.5,flood", grid)
    assert isinstance(f, TidalStream)
    water = ~grid.occ
    assert np.abs(f.divergence()[water]).max() <= 1e-6 * 2.5
    # zero normal flow on every face between water and land, and on the map edge where it is land
    land_x = grid.occ[:, :-1] != grid.occ[:, 1:]
    land_y = grid.occ[:-1, :] != grid.occ[1:, :]
    assert np.all(f.ue[:, 1:-1][land_x] == 0.0) and np.all(f.vn[1:-1, :][land_y] == 0.0)
    assert np.all(f.ue[:, 0][grid.occ[:, 0]] == 0.0) and np.all(f.vn[0, :][grid.occ[0, :]] == 0.0)
    # the interpolated normal component on a land face is zero all along it
    iy, ix = np.argwhere(land_x)[0]
    u, _ = f.velocity(np.full(5, ix + 1.0), iy + np.linspace(0.05, 0.95, 5))
    assert np.all(u == 0.0)
    # the requested peak, in the passage between the Solent and the harbour (x 230-300, y 140-210 px)
    assert f.section_speeds.max() == pytest.approx(2.5)
    u, v = f.sample_grid(grid)
    speed = np.where(water, np.hypot(u, v), 0.0)
    iy, ix = np.unravel_index(np.argmax(speed), speed.shape)
    assert 230 <= ix <= 300 and 140 <= iy <= 210
    # flood into the harbour (north) in the entrance, the ebb the other way, and the M2 period
    assert f.velocity(np.array([ix + 0.5]), np.array([iy + 0.5]), 0.0)[1][0] > 0
    ebb = parse_current("tidal:2.5,ebb", grid)
    assert ebb.velocity(np.array([ix + 0.5]), np.array([iy + 0.5]), 0.0)[1][0] < 0  # type: ignore[union-attr]
    a = f.velocity(np.array([ix + 0.5]), np.array([iy + 0.5]), 1000.0)
    b = f.velocity(np.array([ix + 0.5]), np.array([iy + 0.5]), 1000.0 + M2_PERIOD_S)
    assert np.allclose(a, b)


def test_a_tidal_stream_needs_two_open_boundaries():
    with pytest.raises(CurrentError, match="two places"):
        parse_current("tidal:1,flood", named_map("empty"))


@pytest.mark.parametrize(
    "spec, message",
    [
        ("uniform:1", "2-2 finite numbers"),
        ("uniform:-1,0", "the speed must be 0 to 15 m/s"),
        ("uniform:nan,0", "finite numbers"),
        ("vortices:0,1", "N must be an integer"),
        ("vortices:2.5,1", "N must be an integer"),
        ("tidal:0,ebb", "positive number"),
        ("tidal:2,spring", "expected numbers"),
        ("gulf:1,2", "unknown kind"),
        ("uniform", "expected KIND:ARGS"),
        ("file:/no/such/field.csv", "no such file"),
    ],
)
def test_bad_current_specs_are_one_line_errors(spec, message):
    with pytest.raises(CurrentError, match=message) as info:
        parse_current(spec, load_map("portsmouth"))
    assert "\n" not in str(info.value)


def test_wind_adds_a_downwind_leeway_drift():
    grid = named_map("empty")
    f = parse_current(None, grid, wind="10,270")  # a westerly: the drift sets east at 3% of 10 m/s
    u, v = f.velocity(np.zeros(1), np.zeros(1))  # type: ignore[union-attr]
    assert float(u[0]) == pytest.approx(0.3) and float(v[0]) == pytest.approx(0.0, abs=1e-12)
    both = parse_current("uniform:1,0", grid, wind="10,270")
    assert np.allclose(np.ravel(both.velocity(np.zeros(1), np.zeros(1))), [0.3, 1.0])  # type: ignore[union-attr]


# ------------------------------------------------------------------------------------------------- files
def _write_csv(path: Path, header: str, rows: list[tuple[float, ...]]) -> None:
    path.write_text(header + "\n" + "\n".join(",".join(f"{v:g}" for v in r) for r in rows) + "\n")


def test_csv_field_in_map_px_is_interpolated_linearly(tmp_path):
    grid = named_map("empty")
    rows = [(x, y, 0.001 * x, -0.002 * y) for x in (0.0, 250.0, 500.0) for y in (0.0, 500.0)]
    _write_csv(tmp_path / "f.csv", "x,y,u,v", rows)
    f = load_gridded(tmp_path / "f.csv", grid)
    u, v = f.velocity(np.array([100.5, 333.5]), np.array([20.5, 400.5]))
    assert np.allclose(u, [0.1005, 0.3335]) and np.allclose(v, [-0.041, -0.801])


def test_netcdf_field_in_lat_lon_on_a_georeferenced_map(tmp_path):
    xr = pytest.importorskip("xarray")
    grid = load_map("portsmouth")
    lat, lon = np.linspace(50.70, 50.90, 5), np.linspace(-1.2, -1.0, 6)
    u = np.full((5, 6), 0.4)
    ds = xr.Dataset(
        {"u": (("lat", "lon"), u, {"units": "m/s"}), "v": (("lat", "lon"), -u, {"units": "m s-1"})},
        coords={"lat": lat, "lon": lon},
    )
    ds.to_netcdf(tmp_path / "f.nc", engine="scipy")
    f = load_gridded(tmp_path / "f.nc", grid)
    assert np.allclose(f.u, 0.4) and np.allclose(f.v, -0.4)
    ds["u"].attrs["units"] = "knots"
    ds.to_netcdf(tmp_path / "k.nc", engine="scipy")
    with pytest.raises(CurrentError, match="must be in m/s"):
        load_gridded(tmp_path / "k.nc", grid)


@pytest.mark.parametrize(
    "header, rows, message",
    [
        ("x,y,u", [(0, 0, 1)], "expected columns"),
        ("x,y,u,v", [(0, 0, 1, 0), (1, 0, 1, 0), (0, 1, 1, 0)], "not a regular grid"),
        ("x,y,u,v", [(0, 0, float("nan"), 0), (1, 0, 1, 0), (0, 1, 1, 0), (1, 1, 1, 0)], "NaN"),
        ("lat,lon,u,v", [(0, 0, 1, 0), (1, 0, 1, 0), (0, 1, 1, 0), (1, 1, 1, 0)], "georeferenced map"),
    ],
)
def test_bad_field_files_are_one_line_errors(tmp_path, header, rows, message):
    _write_csv(tmp_path / "bad.csv", header, rows)
    with pytest.raises(CurrentError, match=message) as info:
        load_gridded(tmp_path / "bad.csv", named_map("empty"))
    assert "\n" not in str(info.value)


# ------------------------------------------------------------------------------------------------ physics
def _core(grid: OccupancyGrid, n: int = 1, **kw) -> SingleUSVCore:
    core = SingleUSVCore(grid, n, SingleUSVConfig(**kw), autoreset=False)
    core.reset_envs(np.arange(n), start=(100.0, 100.0, math.pi / 2))
    return core


@pytest.mark.parametrize("vessel", ["paper", "otter"])
def test_constant_heading_in_a_uniform_current_drifts_by_current_times_time(vessel):
    grid = named_map("empty")
    core = _core(grid, speed=30.0, current="uniform:0.6,135", vessel=vessel)
    cu, cv = 0.6 * math.sin(math.radians(135)), 0.6 * math.cos(math.radians(135))
    for k in range(1, 6):
        core.step_turns(np.zeros(1))
        t = k * core.step_s
        assert core.t[0] == pytest.approx(t)
        assert core.x[0] == pytest.approx(100.0 + cu * t, abs=1e-9)  # heading north: all x is drift
        assert core.y[0] == pytest.approx(100.0 + 30.0 * k + cv * t, abs=1e-9)


def test_the_paper_vessel_in_calm_water_is_the_paper_kinematics_exactly():
    grid = named_map("complex")
    rng = np.random.default_rng(0)
    calm = SingleUSVCore(grid, 64, SingleUSVConfig(speed=30.0), autoreset=False)
    still = SingleUSVCore(grid, 64, SingleUSVConfig(speed=30.0, current="uniform:0,0"), autoreset=False)
    for core in (calm, still):
        core.reset(seed=5)
    assert not calm.config.sea and still.config.sea
    for _ in range(10):
        a = rng.integers(0, 13, 64)
        x1, y1, phi1 = advance(calm.x, calm.y, calm.phi, np.deg2rad(np.arange(-60, 61, 10))[a], 30.0)
        out_calm, out_still = calm.step(a), still.step(a)
        assert np.array_equal(calm.x, x1) and np.array_equal(calm.phi, phi1)
        assert np.allclose(still.x, calm.x, atol=1e-9) and np.allclose(still.y, calm.y, atol=1e-9)
        assert np.array_equal(out_calm.collision, out_still.collision)
        assert np.array_equal(out_calm.success, out_still.success)


def test_otter_heading_response_respects_its_yaw_rate_and_settles_on_the_command():
    otter = VESSELS["otter"]
    n = 3
    x, y, phi, r = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    cmd = np.radians([60.0, -30.0, 5.0])
    headings, t = [], 0.0
    for _ in range(40):  # 0.5 s steps: never above 10 deg/s
        tr = sail(otter, x, y, phi, r, cmd, np.full(n, t), 0.5, 1.0, None, 1)
        assert np.all(np.abs(np.degrees(tr.phi - phi)) <= 10.0 * 0.5 + 1e-9)
        x, y, phi, r, t = tr.xs[-1], tr.ys[-1], tr.phi, tr.r, t + 0.5
        headings.append(phi.copy())
    assert np.allclose(phi, cmd, atol=1e-3)  # settled within 20 s
    # a 60 deg turn at 10 deg/s takes at least 6 s
    assert abs(math.degrees(headings[10][0])) < 60.0 - 1.0


def test_otter_step_against_a_fine_brute_force_integration():
    otter = VESSELS["otter"]
    x0, y0, phi0 = np.array([10.0]), np.array([20.0]), np.array([0.3])
    cmd = phi0 + math.radians(50.0)
    tr = sail(otter, x0, y0, phi0, np.zeros(1), cmd, np.zeros(1), 12.0, 2.0, Uniform(0.4, 30.0), 8)
    # brute force: Euler at 1 ms on psi' = r, T r' = clip((cmd - psi) / 4T, +-r_max) - r
    x, y, psi, r = 10.0, 20.0, 0.3, 0.0
    cu, cv = 0.4 * math.sin(math.radians(30.0)) / 2.0, 0.4 * math.cos(math.radians(30.0)) / 2.0
    dt = 1e-3
    for _ in range(12000):
        rc = max(-math.radians(10.0), min(math.radians(10.0), (cmd[0] - psi) / 4.0))
        x += dt * (1.5 * math.cos(psi) + cu)
        y += dt * (1.5 * math.sin(psi) + cv)
        psi, r = psi + dt * r, r + dt * (rc - r)
    assert tr.xs[-1, 0] == pytest.approx(x, abs=0.02) and tr.ys[-1, 0] == pytest.approx(y, abs=0.02)
    assert tr.phi[0] == pytest.approx(psi, abs=1e-3)


def test_collisions_are_tested_on_the_ground_track_sailed():
    from usvnav.maps.geometry import CollisionRaster

    open_water = OccupancyGrid(np.zeros((200, 200), bool), "open", Scenario((60.0, 40.0, math.pi / 2), (190, 190), 5.0))
    free = _core(open_water, speed=60.0, vessel="otter", current="vortices:1,0,1.5")
    free.reset_envs(np.arange(1), start=(60.0, 40.0, math.pi / 2))
    free.step_turns(np.array([-math.radians(60.0)]))  # a hard turn to starboard in a swirl: a curved track
    xs, ys = free.last_track[0][:, 0], free.last_track[1][:, 0]
    k = len(xs) // 2
    ix, iy = int(xs[k]), int(ys[k])
    occ = np.zeros((200, 200), bool)
    occ[iy, ix] = True  # one rock on the track the vessel sails
    chord = CollisionRaster.build(OccupancyGrid(occ, "rock"), 0).segment_blocked(xs[:1], ys[:1], xs[-1:], ys[-1:])
    assert not chord[0]  # the straight line from start to end misses it
    rock = OccupancyGrid(occ, "rock", open_water.scenario)
    core = _core(rock, speed=60.0, vessel="otter", current="vortices:1,0,1.5")
    core.current = free.current  # the same swirl (drawn on the rock-free map)
    core.reset_envs(np.arange(1), start=(60.0, 40.0, math.pi / 2))
    assert core.step_turns(np.array([-math.radians(60.0)])).collision[0]


def test_observation_gains_the_current_in_the_body_frame():
    grid = named_map("empty")
    core = _core(grid, current="uniform:1.5,90")  # flowing east; the vessel heads north (phi = pi / 2)
    obs = core.observe()
    assert obs.shape == (1, 5)
    along, across = obs[0, 3], obs[0, 4]
    assert along == pytest.approx(0.0, abs=1e-6)  # nothing along the heading
    assert across == pytest.approx(-0.5)  # 1.5 m/s to starboard over 3 m/s: -y of the body frame
    lo, hi = core.observation_bounds()
    assert lo.shape == hi.shape == (5,)


def test_current_probes_read_a_vortex_one_step_round_the_vessel():
    # one anticlockwise Rankine vortex at (200, 100), core 20 px, 2 m/s at its edge; the vessel 60 px east of it
    # heading north; four probes 30 px away: ahead (260, 130), port (230, 100), astern (260, 70), starboard (290, 100)
    grid = named_map("empty")
    core = _core(grid, speed=30.0, current="uniform:0,0", current_probes=4)
    core.current = RankineVortices(((200.0, 100.0),), (20.0,), (2.0,), (1,))
    core.x[:], core.y[:] = 260.0, 100.0
    obs = core.observe()
    assert obs.shape == (1, 3 + 2 * 5) and core.observation_bounds()[0].shape == (13,)

    def body(px: float, py: float) -> tuple[float, float]:  # tangential speed 2 x 20 / r, anticlockwise
        dx, dy = px - 200.0, py - 100.0
        k = 2.0 * 20.0 / (dx * dx + dy * dy)
        u, v = -k * dy, k * dx  # east, north; heading north: along = v, across (to port, west) = -u
        return v / 3.0, -u / 3.0

    expected = [body(260, 100), body(260, 130), body(230, 100), body(260, 70), body(290, 100)]
    assert obs[0, 3:] == pytest.approx(np.ravel(expected), abs=1e-6)
    assert obs[0, 3 + 2 * 2] == pytest.approx(2.0 * 20.0 / 30.0 / 3.0, abs=1e-6)  # port probe: nearer, faster
    with pytest.raises(ValueError, match="current_probes"):
        SingleUSVConfig(current_probes=-1)


def test_a_uniform_current_too_strong_to_stem_is_refused():
    grid = named_map("empty")  # start north-west, goal south-east
    with pytest.raises(CurrentError, match="cannot be reached"):
        SingleUSVCore(grid, 1, SingleUSVConfig(current="uniform:4,315"))
    SingleUSVCore(grid, 1, SingleUSVConfig(current="uniform:4,135"))  # with it: fine


def test_sea_state_is_checkpointed():
    grid = named_map("complex")
    core = SingleUSVCore(grid, 4, SingleUSVConfig(vessel="otter", current="vortices:4,1"))
    core.reset(seed=0)
    core.step(np.array([0, 3, 6, 12]))
    arrays = {k: v.copy() for k, v in core.state_arrays().items()}
    assert {"t", "r"} <= arrays.keys()
    other = SingleUSVCore(grid, 4, SingleUSVConfig(vessel="otter", current="vortices:4,1"))
    other.reset(seed=1)
    other.load_state_arrays(arrays)
    a, b = core.step(np.array([1, 2, 3, 4])), other.step(np.array([1, 2, 3, 4]))
    assert np.array_equal(a.obs, b.obs) and np.array_equal(core.r, other.r)


def test_gymnasium_env_with_a_current_passes_check_env():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import usvnav  # noqa: F401
    from usvnav.envs import SINGLE_ID

    env = gym.make(SINGLE_ID, current="vortices:5,2", vessel="otter")
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == (5,)


# ----------------------------------------------------------------------------------------------- planner
@settings(max_examples=25, deadline=None)
@given(
    speed=st.floats(0.0, 2.8),
    direction=st.floats(0.0, 360.0),
    gx=st.integers(60, 460),
    gy=st.integers(60, 460),
)
def test_time_optimal_planner_matches_zermelo_in_a_uniform_current(speed, direction, gx, gy):
    grid = named_map("empty")
    sc = Scenario((40.5, 40.5, 0.0), (gx + 0.5, gy + 0.5), 0.5)
    field = Uniform(speed, direction)
    plan = time_optimal_plan(grid, sc, field, 3.0, margin=0)
    u, v = field.velocity(np.zeros(1), np.zeros(1))
    t_exact, heading = zermelo_uniform(gx - 40.0, gy - 40.0, float(u[0]), float(v[0]), 3.0)
    if not math.isfinite(t_exact):
        assert not plan.success
        return
    assert plan.success and plan.arrival_s == pytest.approx(t_exact, rel=0.01)
    first = plan.headings[0]
    assert abs(math.remainder(first - heading, 2 * math.pi)) <= 0.01 * math.pi


def test_zermelo_uniform_by_hand():
    # 300 m north at 3 m/s against 1 m/s from the north: 150 s, heading north
    t, h = zermelo_uniform(0.0, 300.0, 0.0, -1.0, 3.0)
    assert t == pytest.approx(150.0) and h == pytest.approx(math.pi / 2)
    # 400 m east across a 1.8 m/s northward set: ground speed sqrt(9 - 3.24) = 2.4 m/s, heading south of east
    t, h = zermelo_uniform(400.0, 0.0, 0.0, 1.8, 3.0)
    assert t == pytest.approx(400.0 / 2.4) and h == pytest.approx(-math.asin(0.6))
    assert zermelo_uniform(100.0, 0.0, -3.5, 0.0, 3.0)[0] == math.inf


def test_time_optimal_planner_goes_round_land_and_is_faster_with_the_tide():
    grid = load_map("portsmouth")
    calm = time_optimal_plan(grid, grid.scenario, None, 3.0)
    flood = time_optimal_plan(grid, grid.scenario, parse_current("tidal:2.5,flood", grid), 3.0)
    ebb = time_optimal_plan(grid, grid.scenario, parse_current("tidal:2.5,ebb", grid), 3.0)
    assert calm.success and flood.success and ebb.success
    assert flood.arrival_s < calm.arrival_s < ebb.arrival_s
    from usvnav.planners.common import polyline_collides

    assert not any(polyline_collides(grid, p.points) for p in (calm, flood, ebb))


# ---------------------------------------------------------------------------------------------------- CLI
def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "usvnav.cli", *args], capture_output=True, text=True, timeout=300)


def test_cli_trains_and_evaluates_in_a_current_reproducibly(tmp_path):
    outs = []
    for name in ("a", "b"):
        run = tmp_path / name
        cmd = ["train", "single", "--scenario", "fig10d", "--current", "uniform:0.5,90", "--vessel", "otter",
               "--current-probes", "4", "--episodes", "600", "--seed", "3", "--out", str(run)]  # fmt: skip
        assert _cli(*cmd).returncode in (0, 1)
        assert _cli("eval", str(run)).returncode in (0, 1)  # 1: the greedy rollout does not solve yet
        outs.append(json.loads((run / "eval.json").read_text()))
    a, b = outs
    assert a["vessels"][0]["path"] == b["vessels"][0]["path"]
    assert a["sea"] == {"vessel": "otter", "current": "uniform:0.5,90", "wind": None}
    v = a["vessels"][0]
    assert len(v["time_s"]) == len(v["path"]) and v["time_s"][1] == pytest.approx(50.0 / 3.0)
    assert "arrival_time_s" in a["metrics"] and a["metrics"]["energy"] >= a["steps"]
    assert (tmp_path / "a" / "policy.safetensors").read_bytes() == (tmp_path / "b" / "policy.safetensors").read_bytes()


def test_cli_evaluates_a_run_in_another_sea_and_keeps_its_own_eval(tmp_path):
    run = tmp_path / "run"
    cmd = ["train", "single", "--scenario", "fig10d", "--current", "uniform:0.5,90", "--vessel", "otter",
           "--episodes", "300", "--seed", "1", "--out", str(run)]  # fmt: skip
    assert _cli(*cmd).returncode in (0, 1)
    own = (run / "eval.json").read_bytes()
    r = _cli("eval", str(run), "--current", "uniform:1.5,270", "--wind", "10,0", "--json", str(tmp_path / "w.json"))
    assert r.returncode in (0, 1), r.stderr
    west = json.loads((tmp_path / "w.json").read_text())
    assert west["sea"] == {"vessel": "otter", "current": "uniform:1.5,270", "wind": "10,0"}
    u, v = west["vessels"][0]["current_mps"][0]
    assert u == pytest.approx(-1.5) and v == pytest.approx(-0.3)  # 1.5 m/s west + 3% of a north wind, southward
    assert (tmp_path / "w.png").stat().st_size > 0 and (run / "eval.json").read_bytes() == own
    for args, message in [
        (["--current", "uniform:1,0"], "give --json"),
        (["--vessel", "paper", "--json", str(tmp_path / "x.json")], None),
    ]:
        r = _cli("eval", str(run), *args)
        if message is None:
            assert r.returncode in (0, 1), r.stderr
        else:
            assert r.returncode == 2 and message in r.stderr and len(r.stderr.strip().splitlines()) == 1
    calm = tmp_path / "calm"
    cmd = ["train", "single", "--scenario", "fig10d", "--episodes", "20", "--out", str(calm)]
    assert _cli(*cmd).returncode in (0, 1)
    r = _cli("eval", str(calm), "--current", "uniform:1,0", "--json", str(tmp_path / "c.json"))
    assert r.returncode == 2 and "trained in calm water" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_cli_plan_time_optimal_and_maps_show_a_field(tmp_path):
    r = _cli("plan", "time-optimal", "--map", "portsmouth", "--current", "tidal:2.5,ebb", "--json",
             str(tmp_path / "p.json"), "--plot", str(tmp_path / "p.png"))  # fmt: skip
    assert r.returncode == 0, r.stderr
    result = json.loads((tmp_path / "p.json").read_text())
    assert result["success"] and result["metrics"]["arrival_time_s"] > 0 and (tmp_path / "p.png").stat().st_size
    r = _cli("maps", "show", "portsmouth", "--current", "tidal:2.5,flood", "--png", str(tmp_path / "f.png"))
    assert r.returncode == 0 and (tmp_path / "f.png").stat().st_size > 0


@pytest.mark.parametrize(
    "args",
    [
        ["train", "single", "--scenario", "fig10d", "--current", "tidal:2,ebb", "--episodes", "10"],
        ["train", "single", "--scenario", "fig10d", "--current", "uniform:9,315", "--episodes", "10"],
        ["plan", "time-optimal", "--map", "complex", "--current", "whirl:1"],
        ["maps", "show", "complex", "--current", "file:/nonexistent.nc", "--png", "x.png"],
    ],
)
def test_cli_bad_sea_input_is_one_line_and_exit_2(tmp_path, args):
    if "--episodes" in args:
        args = [*args, "--out", str(tmp_path / "run")]
    r = _cli(*args)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_a_planned_route_sailed_through_the_env_arrives_when_the_planner_says():
    from usvnav.planners.follow import follow_routes

    grid = named_map("empty")
    sc = Scenario((40.5, 40.5, 0.0), (400.5, 300.5), 10.0)
    for spec in (None, "uniform:1.2,200"):
        field = parse_current(spec, grid)
        plan = time_optimal_plan(grid, sc, field, 3.0, margin=0)
        core = SingleUSVCore(grid, 1, SingleUSVConfig(speed=10.0, max_steps=300, vessel="otter", current=spec),
                             sc, autoreset=False)  # fmt: skip
        core.reset_envs(np.arange(1), start=sc.start)
        ro = follow_routes(core, [plan.points])
        assert ro.success[0] and not ro.collision[0]
        # the goal area's edge is reached before the plan's goal point: at most its half-size early
        early = sc.goal_half * math.sqrt(2) * grid.metres_per_px / 1.0
        assert plan.arrival_s - early <= core.arrival_s[0] <= plan.arrival_s * 1.02


def test_arrival_time_is_the_first_entry_into_the_goal_area():
    grid = named_map("empty")
    sc = Scenario((100.0, 100.0, 0.0), (140.0, 100.0), 5.0)
    core = SingleUSVCore(grid, 1, SingleUSVConfig(speed=30.0, vessel="otter"), sc, autoreset=False)
    core.reset_envs(np.arange(1), start=sc.start)
    core.step_turns(np.zeros(1))  # 100 -> 130: not yet
    assert np.isnan(core.arrival_s[0])
    core.step_turns(np.zeros(1))  # 130 -> 160 enters the square [135, 145] in the second of 8 segments
    assert core.arrival_s[0] == pytest.approx(10.0 + 2 * 10.0 / 8)
    core.step_turns(np.zeros(1))  # sailing on (no auto-reset) keeps the first entry
    assert core.arrival_s[0] == pytest.approx(12.5)


def test_geodesic_progress_term_by_hand():
    occ = np.ones((60, 100), bool)
    occ[10:50, 10:90] = False
    occ[10:40, 45:55] = True  # a wall from the south: the way from west to east goes round its north end
    grid = OccupancyGrid(occ, "wall", Scenario((20.0, 20.0, math.pi / 2), (80.0, 20.0), 5.0))
    from dataclasses import replace

    cfg = SingleUSVConfig(speed=10.0)
    cfg = replace(cfg, rewards=replace(cfg.rewards, progress=0.5))
    core = SingleUSVCore(grid, 1, cfg, autoreset=False)
    core.reset_envs(np.arange(1), start=(20.0, 20.0, math.pi / 2))
    g0 = core._to_go(np.array([20.0]), np.array([20.0]))[0]
    out = core.step_turns(np.zeros(1))  # north, along the way round the wall
    g1 = core._to_go(np.array([20.0]), np.array([30.0]))[0]
    assert out.terms["progress"][0] == pytest.approx(0.5 * (g0 - g1))
    assert 0.0 < out.terms["progress"][0] <= 0.5 * 10.0 + 1e-6  # towards the wall's end: some of the 10 px
    core.reset_envs(np.arange(1), start=(60.0, 45.0, 0.0))  # north of the wall, heading east: straight at the goal
    out = core.step_turns(np.zeros(1))
    g0, g1 = (core._to_go(np.array([x]), np.array([45.0]))[0] for x in (60.0, 70.0))
    assert out.terms["progress"][0] == pytest.approx(0.5 * (g0 - g1)) and g0 - g1 > 0
    assert "progress" not in SingleUSVCore(grid, 1, SingleUSVConfig(speed=10.0)).step_turns(np.zeros(1)).terms


def test_chart_observation_points_down_the_geodesic():
    occ = np.ones((60, 100), bool)
    occ[10:50, 10:90] = False
    grid = OccupancyGrid(occ, "box", Scenario((20.0, 30.0, 0.0), (80.0, 30.0), 5.0))
    core = SingleUSVCore(grid, 2, SingleUSVConfig(speed=10.0, observation="chart"), autoreset=False)
    core.reset_envs(np.arange(2), start=(30.0, 30.0, 0.0))
    core.phi[1] = math.pi / 2  # the second heads north: the goal's way lies to starboard
    obs = core.observe()
    assert obs.shape == (2, 6)
    assert obs[0, 3] == pytest.approx(1.0, abs=1e-3) and obs[0, 4] == pytest.approx(0.0, abs=1e-2)
    assert obs[1, 3] == pytest.approx(0.0, abs=1e-2) and obs[1, 4] == pytest.approx(-1.0, abs=1e-3)
    g = core._to_go(np.array([30.0]), np.array([30.0]))[0]
    assert obs[0, 5] == pytest.approx(g / (g + 100.0)) and 40.0 < g < 50.0


def test_a_branch_of_the_sea_core_simulates_ahead_without_touching_the_episodes():
    grid = load_map("portsmouth")
    cfg = SingleUSVConfig(speed=10.0, vessel="otter", current="tidal:2.5,ebb", observation="chart", random_start=True)
    core = SingleUSVCore(grid, 3, cfg, autoreset=False)
    core.reset(seed=4)
    core.t[:] = [0.0, 3600.0, 20000.0]
    before = {k: v.copy() for k, v in core.state_arrays().items()}
    sim = core.branch(np.array([0, 1, 2, 1]))
    turns = np.radians([10.0, -20.0, 0.0, -20.0])
    sim.step_turns(turns)
    assert all(np.array_equal(before[k], v) for k, v in core.state_arrays().items())  # untouched
    core.step_turns(turns[:3])
    assert np.array_equal(sim.x[:3], core.x) and np.array_equal(sim.t[:3], core.t)
    assert sim.x[1] == sim.x[3] and sim.to_go.shape == (4,)


# -------------------------------------------------------------------------------------------------- bench
def test_bench_in_a_current_sails_every_plan_and_times_it_against_the_time_optimal_plan(tmp_path, monkeypatch):
    from usvnav.experiments import bench as B

    maps = [B.SuiteMap("empty", named_map("empty"), 30.0), B.SuiteMap("simple", named_map("simple"), 30.0)]
    monkeypatch.setattr(B, "suite_maps", lambda suite, extra=None: maps)
    sea = B.Sea("uniform:1.2,45", vessel="otter")
    summary = B.bench("paper", 4, ["fmm", "time-optimal"], None, tmp_path, sea=sea, log=lambda m: None)
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["sea"] == {"vessel": "otter", "current": "uniform:1.2,45", "wind": None}
    rows = results["missions"]
    assert len(rows) == 8 and all(r["success"] for r in rows)
    for r in rows:  # a plan sailed is never faster than the fastest plan (its pull-straight tolerance: 1%)
        assert r["arrival_s"] >= 0.99 * r["t_star_s"] > 0 and r["time_ratio"] == r["arrival_s"] / r["t_star_s"]
    assert summary["time-optimal"]["median_time_ratio"] <= summary["fmm"]["median_time_ratio"] + 0.01
    assert "median arrival time / T*" in (tmp_path / "RESULTS.md").read_text()
    with pytest.raises(ValueError, match="does not observe a current"):
        B.bench("paper", 2, ["rl"], None, tmp_path, sea=sea)
    with pytest.raises(ValueError, match="give --current"):
        B.bench("paper", 2, ["time-optimal"], None, tmp_path)
