"""Real harbour maps: shipped presets, the coastline builder, georeferenced paths and their exports."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest

from usvnav.evaluation.export import add_lat_lon, export, geojson, qgc_wpl
from usvnav.maps import load_map, load_png
from usvnav.maps.grid import MapError
from usvnav.maps.harbour import HARBOUR_PRESETS, Georef, build_harbour
from usvnav.planners.common import plan_json
from usvnav.planners.fmm import fmm_plan

HAS_LANDMASK = importlib.util.find_spec("roaring_landmask") is not None
needs_landmask = pytest.mark.skipif(not HAS_LANDMASK, reason="needs the harbour extra (roaring-landmask)")


def cli(*args):
    return subprocess.run([sys.executable, "-m", "usvnav.cli", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("name", sorted(HARBOUR_PRESETS))
def test_presets_load_without_the_extra_and_carry_their_georeference(name):
    g = load_map(name)
    meta = g.georef
    assert meta["crs"] == "EPSG:32630" and len(meta["transform"]) == 6
    assert meta["metres_per_px"] == pytest.approx(meta["transform"][0])
    # the longer side of the box sets the extent: its length in metres over the map's side, to within 3%
    b = meta["bbox"]
    lat_m = (b["lat_max"] - b["lat_min"]) * 111_320.0
    lon_m = (b["lon_max"] - b["lon_min"]) * 111_320.0 * np.cos(np.radians((b["lat_min"] + b["lat_max"]) / 2))
    assert g.metres_per_px == pytest.approx(max(lat_m, lon_m) / g.width, rel=0.03)
    assert set(meta["bbox"]) == {"lat_min", "lat_max", "lon_min", "lon_max"}
    assert {"dataset", "citation", "licence"} <= set(meta["source"])
    # The mission is given in latitude/longitude and converted to px.
    geo = meta["scenario_geo"]
    lat, lon, _ = geo["start_lat_lon_bearing_deg"]
    x, y = Georef(meta, g.height).lonlat_to_px(np.array([lon]), np.array([lat]))
    assert (x[0], y[0]) == pytest.approx(g.scenario.start[:2], abs=1e-6)
    assert 0.05 < g.occ.mean() < 0.8  # land and water both present


def test_georef_round_trip_and_orientation():
    g = load_map("portsmouth")
    ref = Georef(g.georef, g.height)
    x, y = np.array([0.0, 500.0, 250.0]), np.array([500.0, 0.0, 250.0])
    lon, lat = ref.px_to_lonlat(x, y)
    assert lat[0] > lat[1] and lon[1] > lon[0]  # (0, 500) is north-west of (500, 0)
    bx, by = ref.lonlat_to_px(lon, lat)
    np.testing.assert_allclose(bx, x, atol=1e-6)
    np.testing.assert_allclose(by, y, atol=1e-6)


def test_maps_show_renders_a_preset(tmp_path):
    r = cli("maps", "show", "portsmouth", "--png", str(tmp_path / "p.png"))
    assert r.returncode == 0, r.stderr
    assert load_png(tmp_path / "p.png").occ.shape == (500, 500)


@pytest.mark.parametrize(
    "bbox, needle",
    [
        (["50.8", "50.7", "-1.1", "-1.0"], "inverted or empty"),
        (["50.8", "50.8", "-1.1", "-1.0"], "inverted or empty"),
        (["45.0", "48.5", "2.0", "5.0"], "more than the 200 km"),
        (["50.0", "50.0001", "-1.0", "-0.9999"], "too small"),
    ],
)
def test_bad_bbox_is_one_line_exit_2(tmp_path, bbox, needle):
    r = cli("maps", "build", "x", "--bbox", *bbox, "--out", str(tmp_path))
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr
    assert not list(tmp_path.iterdir())


def test_missing_extra_names_what_to_install(monkeypatch):
    import usvnav.maps.harbour as h

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "roaring_landmask" else real(n, *a))
    with pytest.raises(MapError, match=r"pip install 'usvnav\[harbour\]'"):
        h.require_extra()


@needs_landmask
@pytest.mark.parametrize("name", sorted(HARBOUR_PRESETS))
def test_builder_reproduces_the_shipped_preset(name):
    p = HARBOUR_PRESETS[name]
    built = build_harbour(name, p.bbox, p.size, p.source)
    np.testing.assert_array_equal(built.occ, load_map(name).occ)


@needs_landmask
@pytest.mark.parametrize(
    "bbox, needle",
    [
        (["46.00", "46.05", "2.00", "2.05"], "all land"),
        (["49.00", "49.05", "-5.00", "-4.95"], "all water"),
    ],
)
def test_all_land_or_all_water_is_refused(tmp_path, bbox, needle):
    r = cli("maps", "build", "x", "--bbox", *bbox, "--out", str(tmp_path))
    assert r.returncode == 2 and needle in r.stderr


@needs_landmask
def test_start_on_land_is_refused(tmp_path):
    p = HARBOUR_PRESETS["portsmouth"]
    b = p.bbox
    r = cli(
        "maps",
        "build",
        "x",
        "--bbox",
        *map(str, (b.lat_min, b.lat_max, b.lon_min, b.lon_max)),
        "--start",
        "50.80",
        "-1.15",
        "0",
        "--goal",
        *map(str, p.goal),
        "--out",
        str(tmp_path),
    )
    assert r.returncode == 2 and "on land" in r.stderr


@needs_landmask
@pytest.mark.parametrize("name", ["portsmouth", "plymouth"])
def test_exported_paths_are_on_water_and_the_mission_parses(tmp_path, name):
    from pymavlink import mavwp

    from usvnav.maps.harbour import landmask

    g = load_map(name)
    result = add_lat_lon(plan_json(g, g.scenario, fmm_plan(g, g.scenario), name, 20.0), g)
    assert result["success"]
    files = export(result, g.metres_per_px, tmp_path / "p.geojson", tmp_path / "p.waypoints", tmp_path / "p.csv")
    assert len(files) == 3
    lat_lon = np.array(result["vessels"][0]["lat_lon"])
    on_land = np.asarray(landmask("gshhg").contains_many(lat_lon[:, 1].copy(), lat_lon[:, 0].copy()))
    assert not on_land.any(), f"{on_land.sum()} exported points are on land"
    gj = json.loads((tmp_path / "p.geojson").read_text())
    assert gj["features"][0]["geometry"]["type"] == "LineString"
    np.testing.assert_allclose(np.array(gj["features"][0]["geometry"]["coordinates"])[:, ::-1], lat_lon)
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(tmp_path / "p.waypoints"))
    assert n == len(lat_lon)
    wps = [loader.wp(i) for i in range(n)]
    np.testing.assert_allclose([[w.x, w.y] for w in wps], lat_lon, atol=1e-7)
    assert all(w.command == 16 for w in wps)
    rows = (tmp_path / "p.csv").read_text().splitlines()
    assert rows[0].startswith("vessel,point,x_px,y_px,phi_rad,x_m,y_m,lat,lon") and len(rows) == len(lat_lon) + 1


def test_export_of_a_non_georeferenced_map_is_a_clear_error(tmp_path):
    from usvnav.maps import named_map

    g = named_map("simple")
    result = add_lat_lon(plan_json(g, g.scenario, fmm_plan(g, g.scenario), "simple", 30.0), g)
    with pytest.raises(MapError, match="not georeferenced"):
        geojson(result)
    assert qgc_wpl([[50.0, -1.0]]).splitlines()[0] == "QGC WPL 110"


@pytest.mark.slow
def test_eval_and_export_of_a_harbour_run(tmp_path):
    run = tmp_path / "run"
    r = cli(
        "train",
        "single",
        "--map",
        "plymouth",
        "--speed",
        "20",
        "--safety-half",
        "3",
        "--episodes",
        "200",
        "--quiet",
        "--out",
        str(run),
    )
    assert r.returncode == 0, r.stderr
    ev = json.loads((run / "eval.json").read_text())
    v = ev["vessels"][0]
    assert len(v["lat_lon"]) == len(v["path"]) and "length_m" in v and ev["crs"] == "EPSG:32630"
    assert ev["metrics"]["path_length_m"] == pytest.approx(ev["metrics"]["path_length_px"] * ev["metres_per_px"])
    r = cli("export", str(run), "--geojson", str(tmp_path / "a.geojson"), "--csv", str(tmp_path / "a.csv"))
    assert r.returncode == 0, r.stderr
    r = cli("export", str(run), "--waypoints", str(tmp_path / "a.txt"))
    if ev["success"]:
        assert r.returncode == 0, r.stderr
        assert (tmp_path / "a.txt").read_text().startswith("QGC WPL 110\n")
    else:  # a rollout that collides is no mission to hand to a vehicle
        assert r.returncode == 2 and "does not arrive collision-free" in r.stderr and not (tmp_path / "a.txt").exists()


def test_the_mission_carries_each_waypoint_course_and_the_speed_command(tmp_path):
    from pymavlink import mavwp

    from usvnav.evaluation.export import MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT

    (tmp_path / "m.waypoints").write_text(qgc_wpl([[50.0, -1.0], [50.001, -1.0], [50.001, -0.999]], speed_mps=2.5))
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(tmp_path / "m.waypoints")) == 4
    wps = [loader.wp(i) for i in range(4)]
    assert [w.command for w in wps] == [MAV_CMD_NAV_WAYPOINT, MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT,
                                        MAV_CMD_NAV_WAYPOINT]  # fmt: skip
    assert (wps[1].param1, wps[1].param2) == (1, 2.5)  # ground speed, m/s
    # north, then east: true courses clockwise from true north (east along a parallel starts 0.0004 deg left of 90)
    assert wps[2].param4 == 0.0 and wps[3].param4 == pytest.approx(90.0, abs=1e-3)
    assert [(round(w.x, 6), round(w.y, 6)) for w in (wps[0], wps[2], wps[3])] == [(50.0, -1.0), (50.001, -1.0),
                                                                                 (50.001, -0.999)]  # fmt: skip
