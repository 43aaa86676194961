"""Traffic in the plan: the traffic files (CSV in px and lat/lon, AIS NMEA through pyais), targets kept off land,
``usvnav plan rl --traffic`` timed and judged target by target (re-judged here independently), and ``usvnav bench
imazu`` on a few situations."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pyais import encode_dict

import usvnav
from usvnav.cli import main
from usvnav.maps.grid import OccupancyGrid
from usvnav.schemas import validate
from usvnav.traffic import Targets, judge
from usvnav.traffic.ais import AISError, read_ais
from usvnav.traffic.files import KNOT_MPS, TrafficError, check_on_water, read_traffic
from usvnav.traffic.judge import Rules

MMSI = 235000001


def nmea(kind: int, seq: int = 1, **fields) -> list[str]:
    return encode_dict({"msg_type": kind, "mmsi": MMSI, **fields}, talker_id="AI", sentence_type="VDM",
                       radio_channel="A", seq_id=seq)  # fmt: skip


def position(kind: int, lat: float, lon: float, sog: float, cog: float) -> str:
    return nmea(kind, lat=lat, lon=lon, speed=sog, course=cog)[0]


# ------------------------------------------------------------------------------------------------ AIS NMEA
@pytest.mark.parametrize("kind", [1, 2, 3, 18])
def test_position_reports_of_every_type_decode_to_their_values(kind):
    text = f"100 {position(kind, 50.68, -1.95, 6.5, 123.4)}\n130.5 {position(kind, 50.681, -1.949, 6.0, 120.0)}\n"
    reports, names = read_ais(text)
    assert [r.t_s for r in reports] == [0.0, 30.5]  # from the earliest line
    r = reports[0]
    assert (r.mmsi, r.lat, r.lon, r.sog_kn, r.cog_deg) == (MMSI, pytest.approx(50.68), pytest.approx(-1.95), 6.5,
                                                           pytest.approx(123.4))  # fmt: skip
    assert names == {}


def test_type_5_names_the_target_and_every_time_form_reads():
    from datetime import datetime

    static = nmea(5, shipname="CONDOR", seq=3)
    unix = int(datetime.fromisoformat("2026-12-22T10:00:10+00:00").timestamp())
    assert len(static) == 2  # a two-sentence message
    lines = [
        f"2026-12-22T10:00:00Z {static[0]}",
        f"2026-12-22T10:00:00Z {static[1]}",
        f"\\c:{unix}*00\\{position(1, 50.68, -1.95, 5.0, 90.0)}",  # ten seconds later, as a tag block
        f"2026-12-22T10:00:20+00:00,{position(1, 50.68, -1.94, 5.0, 90.0)}",
    ]
    reports, names = read_ais("\n".join(lines))
    assert names == {MMSI: "CONDOR"}
    assert [r.t_s for r in reports] == [10.0, 20.0]


@pytest.mark.parametrize(
    "line, words",
    [
        ("!AIVDM,1,1,,A,13P7@hOP11Oo4ePLwu@4lP01P000,0*32", "no time"),
        ("12 !AIVDM,1,1,,A,13P7@hOP11Oo4ePLwu@4lP01P000,0*33", "does not decode (its checksum is wrong)"),
        ("12 !AIVDM,garbage", "not an !AIVDM/!AIVDO sentence"),
        ("12 !GPGGA,1,1,,A,x,0*00", "not an !AIVDM/!AIVDO sentence"),
        ("yesterday !AIVDM,1,1,,A,13P7@hOP11Oo4ePLwu@4lP01P000,0*32", "neither seconds nor ISO 8601"),
        (f"12 {position(1, 91.0, 181.0, 5.0, 90.0)}", "has no position"),
        (f"12 {position(1, 50.0, -1.0, 5.0, 360.0)}", "no course over ground"),
    ],
)
def test_a_corrupt_line_is_one_line_naming_it(line, words):
    good = f"10 {position(1, 50.68, -1.95, 6.5, 123.4)}"
    with pytest.raises(AISError) as err:
        read_ais(f"{good}\n{line}\n", "f.nmea")
    message = str(err.value)
    assert "\n" not in message and message.startswith("f.nmea line 2: ") and words in message, message


def test_a_multi_sentence_message_missing_a_part_is_refused():
    first, _ = nmea(5, shipname="CONDOR", seq=3)
    with pytest.raises(AISError, match="ends before its last part"):
        read_ais(f"10 {position(1, 50.68, -1.95, 6.5, 123.4)}\n11 {first}\n")


# ------------------------------------------------------------------------------------------ traffic files
@pytest.fixture(scope="module")
def poole_route():
    return usvnav.plan("poole")


def water_track(route, k: int = 3, sog_mps: float = 3.0) -> list[tuple[float, float, float, float]]:
    """(t_s, x, y, course) along the route's legs k..k+2 at ``sog_mps``, reversed (a target coming the other
    way), stopping at its end: on water by construction."""
    p = route.path_px[k : k + 3, :2][::-1]
    mpp = route.grid.metres_per_px
    t = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T) * mpp / sog_mps)])
    course = [math.degrees(math.atan2(*(p[i + 1] - p[i]))) % 360 for i in range(len(p) - 1)] + [0.0]
    return [(float(a), float(b[0]), float(b[1]), c) for a, b, c in zip(t, p, course, strict=True)]


def test_lat_lon_and_ais_files_give_the_px_targets(poole_route, tmp_path):
    grid = poole_route.grid
    from usvnav.maps.harbour import Georef

    geo = Georef(grid.georef, grid.height)
    x, y = poole_route.path_px[4, :2]
    lo, la = geo.px_to_lonlat(np.array([x]), np.array([y]))
    (tmp_path / "geo.csv").write_text(f"id,t_s,lat,lon,cog_deg,sog_kn\nferry,0,{la[0]:.8f},{lo[0]:.8f},45.0,10.0\n")
    t = read_traffic(tmp_path / "geo.csv", grid)
    assert t.ids == ("ferry",)
    assert t.positions(0.0)[0, 0] == pytest.approx([x, y], abs=1e-3)
    v = t.velocities(0.0)[0, 0]
    assert np.hypot(*v) == pytest.approx(10 * KNOT_MPS / grid.metres_per_px, rel=1e-9)
    # true 45 deg in the grid frame: grid north's true bearing taken off
    north = float(geo.true_bearing(np.array([x]), np.array([y]), np.array([math.pi / 2]))[0])
    assert math.degrees(math.atan2(v[0], v[1])) % 360 == pytest.approx((45.0 - north) % 360, abs=1e-6)
    (tmp_path / "ferry.nmea").write_text(f"5 {position(1, float(la[0]), float(lo[0]), 10.0, 45.0)}\n")
    a = read_traffic(tmp_path / "ferry.nmea", grid)
    assert a.ids == (str(MMSI),)
    assert a.positions(0.0)[0, 0] == pytest.approx([x, y], abs=0.05)  # AIS positions are 1/10000 minute
    assert a.velocities(0.0)[0, 0] == pytest.approx(v, abs=1e-4)


def test_a_target_through_land_is_refused_and_one_off_the_chart_is_not():
    occ = np.zeros((100, 100), bool)
    occ[40:60, 40:60] = True  # an island
    grid = OccupancyGrid(occ, "island", None, 10.0)
    through = Targets.from_rows([("T1", 0.0, 10.0, 50.0, 90.0, 1.0)])  # due east at 1 px/s: the island at 30 s
    with pytest.raises(TrafficError, match="target T1 enters land between t_s 0 and 100"):
        check_on_water(through, grid, 100.0)
    check_on_water(through, grid, 25.0)  # not yet there
    past = Targets.from_rows([("T2", 0.0, 10.0, 20.0, 90.0, 1.0)])  # passes south of it, then off the chart
    check_on_water(past, grid, 1000.0)
    around = Targets.from_rows([("T3", 0.0, 10.0, 30.0, 90.0, 1.0), ("T3", 80.0, 90.0, 30.0, 0.0, 0.0)])
    check_on_water(around, grid, 1000.0)
    on_land = Targets.from_rows([("T4", 0.0, 50.0, 50.0, 0.0, 0.0)])
    with pytest.raises(TrafficError, match="target T4 enters land between t_s 0 and 10 .from x 50.0, y 50.0 px."):
        check_on_water(on_land, grid, 10.0)


# ----------------------------------------------------------------------------------------- plan --traffic
def brute_cpa(t_own, xy_own, targets: Targets, k: int, dt: float = 0.05) -> tuple[float, float]:
    """The least distance by dense sampling, independent of the judge's piecewise algebra."""
    ts = np.arange(t_own[0], t_own[-1], dt)
    own = np.stack([np.interp(ts, t_own, xy_own[:, 0]), np.interp(ts, t_own, xy_own[:, 1])], axis=1)
    d = np.linalg.norm(targets.positions(ts)[k] - own, axis=1)
    i = int(np.nanargmin(d))
    return float(d[i]), float(ts[i])


def test_plan_with_traffic_is_timed_and_judged_as_an_independent_computation_says(poole_route, tmp_path):
    rows = water_track(poole_route, 3)
    csv = "id,t_s,x,y,cog_deg,sog_mps\n" + "".join(
        f"ferry,{t:.3f},{x:.4f},{y:.4f},{c:.3f},{0.0 if i == len(rows) - 1 else 3.0}\n"
        for i, (t, x, y, c) in enumerate(rows)
    )  # fmt: skip
    (tmp_path / "ferry.csv").write_text(csv)
    out = tmp_path / "plan.json"
    rc = main(["plan", "rl", "--map", "poole", "--traffic", str(tmp_path / "ferry.csv"), "--json", str(out)])
    assert rc in (0, 1)
    result = json.loads(out.read_text())
    validate("plan", result)
    v, mpp = result["vessels"][0], result["metres_per_px"]
    t, path = np.asarray(v["t_s"]), np.asarray(v["path"])
    assert t[0] == 0 and np.all(np.diff(t) > 0)
    legs = np.hypot(*np.diff(path[:, :2], axis=0).T) * mpp
    assert np.diff(t) == pytest.approx(legs / result["speed_mps"], rel=1e-9)  # the times are the speed's
    targets = read_traffic(tmp_path / "ferry.csv", usvnav.load_map("poole"))
    (e,) = result["metrics"]["encounters"]
    cpa, when = brute_cpa(t, path[:, :2], targets, 0)
    assert e["cpa_m"] == pytest.approx(cpa * mpp, abs=0.05 * 3.0 + 1e-6)
    assert e["cpa_t_s"] == pytest.approx(when, abs=1.0)
    again = judge(t, path[:, :2] * mpp, targets.scaled(mpp), Rules(), float(90.0 - math.degrees(path[0, 2])) % 360)
    assert again[0].cpa == pytest.approx(e["cpa_m"]) and again[0].complies == e["complies"]
    assert (again[0].encounter.value if again[0].encounter else None) == e["encounter"]
    target_path = np.asarray(result["targets"][0]["path"])
    assert target_path[:, :2] == pytest.approx(targets.positions(np.asarray(result["targets"][0]["t_s"]))[0])
    assert e["domain_intruded"] is False and e["collision"] is False
    assert result["metrics"]["traffic"]["rules"]["domain_radius"] == 50.0


@pytest.mark.parametrize(
    "argv, words",
    [
        (["plan", "rl", "--map", "complex", "--traffic", "T"], "has no scale"),
        (["plan", "fmm", "--map", "poole", "--traffic", "T"], "--traffic: not an option of fmm planning"),
        (["plan", "rl", "--map", "poole", "--domain-m", "20"], "give --traffic too"),
        (["plan", "rl", "--map", "poole", "--traffic", "missing.csv"], "does not exist"),
        (["plan", "rl", "--map", "poole", "--traffic", "BAD"], "line 2: 5 values, the header has 6"),
        (["plan", "rl", "--map", "poole", "--traffic", "LAND"], "target ferry enters land"),
        (["plan", "rl", "--map", "poole", "--traffic", "SWAPPED"], "latitude and longitude swapped?"),
    ],
)
def test_plan_traffic_errors_are_one_line_exit_2(argv, words, tmp_path, capsys, poole_route):
    (tmp_path / "T").write_text("id,t_s,x,y,cog_deg,sog_mps\nferry,0,10,10,0,1\n")
    (tmp_path / "BAD").write_text("id,t_s,x,y,cog_deg,sog_mps\nferry,0,10,10,0\n")
    x, y = poole_route.path_px[4, :2]
    (tmp_path / "LAND").write_text(f"id,t_s,x,y,cog_deg,sog_mps\nferry,0,{x},{y},0,8\n")  # north into the land
    (tmp_path / "SWAPPED").write_text("id,t_s,lat,lon,cog_deg,sog_kn\nferry,0,-1.95,50.68,90,5\n")  # lon, lat
    argv = [str(tmp_path / a) if a in ("T", "BAD", "LAND", "SWAPPED", "missing.csv") else a for a in argv]
    try:
        rc = main(argv)
    except SystemExit as ex:
        rc = ex.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("usvnav: error: ") and words in err[0], err


# -------------------------------------------------------------------------------------------- bench imazu
def test_bench_imazu_keeps_the_rules_in_the_textbook_situations(tmp_path):
    out = tmp_path / "imazu"
    rc = main(
        [
            "bench",
            "imazu",
            "--situations",
            "1",
            "2",
            "4",
            "--methods",
            "rl",
            "--tcpa-s",
            "300",
            "--animate",
            "1",
            "--out",
            str(out),
        ]
    )  # fmt: skip (300 s to the meeting: a smaller chart than the default 600 s)
    assert rc == 0
    result = json.loads((out / "results.json").read_text())
    rows = {r["situation"]: r for r in result["rows"]}
    assert [rows[n]["encounters"][0]["encounter"] for n in (1, 2, 4)] == ["head-on", "crossing give-way",
                                                                         "crossing stand-on"]  # fmt: skip
    for r in rows.values():
        assert r["arrived"] and not r["domain_intruded"] and r["complies"], r["encounters"]
        assert r["time_lost"] <= 0.15
    assert (out / "imazu_01.png").stat().st_size > 10_000 and (out / "imazu_01.gif").read_bytes()[:4] == b"GIF8"
    assert "| rl | 3 | 3 | 0 | 0 | 3 |" in (out / "RESULTS.md").read_text()


# ------------------------------------------------------------------------------------ targets that behave
def open_raster(size: int = 400) -> object:
    from usvnav.maps.geometry import CollisionRaster

    return CollisionRaster.build(OccupancyGrid(np.zeros((size, size), bool), "open", None, 1.0), 0)


def test_a_target_gives_way_only_when_the_rules_say_it_must():
    from usvnav.traffic.behaviours import GIVES_WAY, Behaving, TrafficSim

    rules = Rules(domain_radius=5.0, risk_dcpa=20.0, risk_tcpa_s=100.0)
    # the target sails west at 1 px/s, the own vessel north at 1 px/s, both reaching (200, 200) at t = 60
    west = np.array([[0.0, 260.0, 200.0, -1.0, 0.0]])
    own_v = np.array([0.0, 1.0])
    sim = TrafficSim([Behaving("T", GIVES_WAY, west.copy())], open_raster(), rules)
    for k in range(10):
        t0 = 10.0 * k
        sim.step(t0, t0 + 10.0, np.array([200.0, 140.0]) + own_v * t0, own_v)
    v = sim.realized().velocities(np.array([5.0, 55.0]))[0]
    # the own vessel is on the target's port side: the target stands on (crossing), it keeps its course
    assert v[1] == pytest.approx([-1.0, 0.0])
    east = np.array([[0.0, 140.0, 200.0, 1.0, 0.0]])  # now the own vessel is on its starboard side: it gives way
    sim = TrafficSim([Behaving("T", GIVES_WAY, east.copy())], open_raster(), rules)
    for k in range(10):
        t0 = 10.0 * k
        sim.step(t0, t0 + 10.0, np.array([200.0, 140.0]) + own_v * t0, own_v)
    done = sim.realized()
    course = math.degrees(math.atan2(*done.velocities(np.array([25.0]))[0, 0])) % 360
    assert course == pytest.approx(90.0 + 40.0)  # 40 deg to starboard of east
    seen = sim.forecast(25.0)  # what AIS tells at 25 s: the state then, held
    assert seen.positions(35.0)[0, 0] == pytest.approx(done.positions(25.0)[0, 0] + 10.0 * done.velocities(25.0)[0, 0])


def test_bench_traffic_runs_the_harbours_and_the_blind_route_meets_its_targets(tmp_path):
    out = tmp_path / "traffic"
    rc = main(["bench", "traffic", "--n", "2", "--out", str(out)])
    assert rc == 0  # no collision with any target
    result = json.loads((out / "results.json").read_text())
    rl, blind = result["summary"]["rl"], result["summary"]["rl-blind"]
    assert rl["missions"] == blind["missions"] == 2 and rl["targets"] == blind["targets"] >= 4
    assert rl["missions_with_collision"] == 0
    assert blind["missions_with_collision"] >= 1  # every target is laid across the blind route
    assert {r["map"] for r in result["rows"]} == {"portsmouth", "plymouth"}
    assert "| rl | 2 | 2 (100.0%) | 0 |" in (out / "RESULTS.md").read_text()


def test_the_documented_example_traffic_keeps_the_rules():
    from usvnav.traffic.files import read_traffic

    path = Path(__file__).resolve().parents[1] / "docs" / "examples" / "poole_traffic.csv"
    route = usvnav.plan("poole", traffic=path)
    assert route.success and len(route.encounters) == len(read_traffic(path, route.grid).ids) == 3
    assert not any(e["domain_intruded"] or e["collision"] for e in route.encounters)
    assert all(e["complies"] is not False for e in route.encounters)
    assert "among 3 targets" in route.summary()
