"""Hostile input, as a hostile user would give it, to every external file reader and to the commands: one line and
exit 2 (or an honest result), never a traceback, a leaked warning, a hang or a silent acceptance.

The hand cases are the second audit's findings (issue 41), each a test that failed before its fix; the readers
are fuzzed with hypothesis. ``USVNAV_HOSTILE_EXAMPLES`` sets the fuzz examples per reader (default 40 here;
``benchmarks/hostile.py`` runs the exhaustive version).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from usvnav.cli import main
from usvnav.maps import MapError, OccupancyGrid, Scenario, save_npy

EXAMPLES = int(os.environ.get("USVNAV_HOSTILE_EXAMPLES", "40"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), database=None)
pytestmark = pytest.mark.timeout(120)  # a hang is a failure, not a stuck CI


def run(argv: list[str]) -> tuple[int, list[str], str]:
    """(exit status, non-empty stderr lines, stderr and every warning) of ``usvnav ARGV`` in this process."""
    err, out = io.StringIO(), io.StringIO()
    with (
        warnings.catch_warnings(record=True) as caught,
        contextlib.redirect_stderr(err),
        contextlib.redirect_stdout(out),
    ):
        warnings.simplefilter("always")
        try:
            rc = main(argv)
        except SystemExit as e:
            rc = int(e.code or 0)
    text = err.getvalue() + "".join(f"\n{w.category.__name__}: {w.message}" for w in caught)
    return rc, [ln for ln in err.getvalue().splitlines() if ln.strip()], text


def refused(argv: list[str], *words: str) -> str:
    rc, lines, text = run(argv)
    assert rc == 2 and len(lines) == 1 and "Traceback" not in text and "Warning" not in text, text
    assert lines[0].startswith("usvnav: error: ") and all(w in lines[0] for w in words), lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("hostile")


@pytest.fixture(scope="module")
def small_map(folder) -> Path:
    occ = np.zeros((60, 60), bool)
    occ[25:35, 25:35] = True
    path = folder / "isle.npy"
    save_npy(OccupancyGrid(occ, "isle", Scenario((8.0, 8.0, 0.0), (52.0, 52.0), 5.0)), path)
    return path


def polygon_geojson(ring: list, crs: str | None = None) -> str:
    doc: dict = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [ring]}}]}  # fmt: skip
    if crs is not None:
        doc["crs"] = {"type": "name", "properties": {"name": crs}}
    return json.dumps(doc)  # NaN is written as NaN: GDAL reads it, as a hostile file would have it


ISLAND = [[-1.9, 50.68], [-1.92, 50.70], [-1.95, 50.72], [-1.9, 50.68]]


# ------------------------------------------------------------------------------------------------- hand cases
@pytest.mark.parametrize(
    "name, ring, crs, words",
    [
        ("nan", [[-1.9, 50.68], [float("nan"), 50.7], [-1.95, 50.72], [-1.9, 50.68]], None, ["not a finite number"]),
        ("one-point", [[-1.9, 50.68]], None, ["feature 1"]),
        ("two-point", [[-1.9, 50.68], [-1.95, 50.72]], None, ["feature 1"]),
        ("unknown-crs", ISLAND, "EPSG:999999", ["unknown CRS 'EPSG:999999'"]),
    ],
)
def test_a_malformed_chart_is_refused_naming_the_feature(name, ring, crs, words, folder):
    path = folder / f"{name}.geojson"
    path.write_text(polygon_geojson(ring, crs))
    refused(["maps", "build", f"t-{name}", "--source", str(path), "--bbox", "50.6", "50.8", "-2.0", "-1.8",
             "--out", str(folder / "built")], str(path), *words)  # fmt: skip
    assert not (folder / "built").exists()


@pytest.mark.parametrize(
    "content, words",
    [
        ("", ["not a readable CSV"]),
        ("x,y,u,v\n", ["two distinct"]),
        ("x,y,u,v\n1,2,3\n", ["Line #2"]),
        ("x,y,u,v\n0,0,1e300,0\n0,10,0,0\n10,0,0,0\n10,10,0,0\n", ["beyond any sea"]),
        ("x,y,u,v\n0,0,nan,0\n0,10,0,0\n10,0,0,0\n10,10,0,0\n", ["finite"]),
        ("a,b\n1,2\n", ["expected columns"]),
        ("\xff\xfe\x00garbage", ["not a readable CSV"]),
    ],
)
def test_a_malformed_current_file_is_one_line(content, words, folder, small_map):
    path = folder / f"current{abs(hash(content))}.csv"
    path.write_bytes(content.encode("latin-1"))
    refused(["plan", "time-optimal", "--map", str(small_map), "--current", f"file:{path}"], *words)


@pytest.mark.parametrize(
    "spec, words",
    [
        ("vortices:3,1,1e308", ["edge speed", "15 m/s"]),
        ("uniform:1e300,90", ["speed"]),
        ("tidal:-1,ebb", ["peak speed"]),
        ("uniform:nan,90", ["finite"]),
        ("vortices:1e9,1", ["N must be"]),
        ("nonsense", ["KIND:ARGS"]),
    ],
)
def test_a_hostile_current_spec_is_one_line_without_a_warning(spec, words, small_map):
    refused(["plan", "time-optimal", "--map", str(small_map), "--current", spec], *words)


@pytest.mark.parametrize(
    "sidecar, words",
    [
        ('{"a":' * 50_000 + "1" + "}" * 50_000, ["nested too deeply"]),
        ('{"crs": "NOT_A_CRS"}', ["unknown CRS 'NOT_A_CRS'"]),
        ('{"metres_per_px": NaN}', ["NaN is not a JSON number"]),
        ('{"metres_per_px": -1}', ["metres_per_px"]),
        ('{"scenario": {"start": [1, 2], "goal": [3, 4]}}', ["scenario.start"]),
        ('{"transform": [1, 0, 0, 0, -1, 0]}', ["needs its 'crs'"]),
        ("[1, 2]", ["JSON object"]),
        ('{"bbox": {"lat_min": "x", "lat_max": 1, "lon_min": 0, "lon_max": 1}}', ["'bbox'"]),
        ('{"bbox": [50.7, 50.8, -1.2, -1.0]}', ["'bbox' must be an object"]),
        ('{"crs": "EPSG:32630", "transform": [0, 0, 0, 0, 0, 0], "metres_per_px": 1}', ["not invertible"]),
        ('{"crs": "EPSG:32630", "transform": [10, 0, 0, 0, -10, 0]}', ["'metres_per_px' is missing", "10 m a px"]),
        ('{"crs": "EPSG:32630", "transform": [10, 0, 0, 0, -10, 0], "metres_per_px": 1}', ["disagrees"]),
        ('{"kind": "plan", "vessels": []}', ["unknown sidecar key 'kind'"]),
        ("{", ["not a readable JSON sidecar"]),
    ],
)
def test_a_malformed_sidecar_is_refused_even_for_a_px_plan(sidecar, words, folder):
    """A sidecar that cannot be right is refused whatever the plan uses of it (a px-only plan included)."""
    occ = np.zeros((40, 40), bool)
    name = f"side{abs(hash(sidecar)) % 10**8}"
    np.save(folder / f"{name}.npy", occ)
    (folder / f"{name}.json").write_text(sidecar)
    refused(["plan", "fmm", "--map", str(folder / f"{name}.npy"), "--start", "5", "5", "0", "--goal", "35", "35"],
            *words)  # fmt: skip


@pytest.mark.parametrize("method", ["rl", "fmm", "astar", "apf", "time-optimal"])
@pytest.mark.parametrize("goal", [("8", "8"), ("10", "11")])  # equal to the start; the start inside the goal
def test_a_start_in_the_goal_is_a_defined_case_with_strict_json(method, goal, small_map, folder):
    out = folder / f"sg-{method}-{goal[0]}.json"
    rc, lines, text = run(["plan", method, "--map", str(small_map), "--start", "8", "8", "0", "--goal", *goal,
                           "--goal-half", "5", "--json", str(out)])  # fmt: skip
    assert rc == 0 and "Warning" not in text, text

    def refuse(name: str) -> None:
        raise AssertionError(f"{name} in the plan JSON")

    doc = json.loads(out.read_text(), parse_constant=refuse)
    assert doc["success"] and doc["steps"] == 0 and doc["vessels"][0]["path"] == [[8.0, 8.0, 0.0]]
    assert doc["metrics"]["geodesic_px"] == 0.0 and doc["metrics"]["path_length_px"] == 0.0
    assert doc["metrics"]["ratio_to_geodesic"] is None


def test_a_plan_over_its_memory_budget_is_refused_before_allocating(folder):
    """A 20,000 px map loads (400 MB); every planner's estimate exceeds the default budget, and a small budget
    refuses a small map, each in one line naming what fits."""
    import usvnav
    from usvnav.planners.memory import PlanMemoryError, check_plan_memory

    huge = OccupancyGrid(np.zeros((20_000, 20_000), bool), "huge20000")
    for method in ("rl", "fmm", "astar", "apf", "time-optimal"):
        with pytest.raises(
            PlanMemoryError, match="over its budget of 16 GB; the largest square map that fits is about"
        ):
            check_plan_memory(huge, method, 2.0, 16.0)
    with pytest.raises(PlanMemoryError, match=r"\(20000 x 20000 px\) would need about"):
        usvnav.plan(huge, (100, 100, 45), (19_000, 19_000), "fmm")  # refused before the mission check's arrays
    del huge
    small = folder / "m300.npy"
    np.save(small, np.zeros((300, 300), bool))
    refused(["plan", "fmm", "--map", str(small), "--start", "10", "10", "0", "--goal", "290", "290",
             "--memory-budget", "0.3"], "over its budget of 0.3 GB", "fit")  # fmt: skip


def test_the_estimate_counts_the_margin_raster_by_hand():
    """Hand-computed: 1000 x 1000 px at the margin raster's 4 fine cells a px a side (16 M fine cells), and 5000 px
    where the raster is capped at the map's own cells (one a px)."""
    from usvnav.planners.memory import BASE_BYTES, SHARES, SPREAD, largest_side, plan_memory_estimate

    est = plan_memory_estimate(1000, 1000, "fmm", margin=True)
    assert est == {"base": BASE_BYTES, "planner": int(SPREAD * SHARES["fmm"].per_cell * 1e6),
                   "margin raster": int(SPREAD * SHARES["fmm"].per_fine_cell * 16e6)}  # fmt: skip
    assert plan_memory_estimate(5000, 5000, "fmm", margin=True)["margin raster"] == int(
        SPREAD * SHARES["fmm"].per_fine_cell * 25e6
    )
    assert plan_memory_estimate(1000, 1000, "fmm", margin=False)["margin raster"] == 0
    for method, budget in (("astar", 4e9), ("fmm", 5.61e9), ("rl", 2.5e9)):  # against brute force: the estimate
        need = [sum(plan_memory_estimate(n, n, method, True).values()) for n in range(2, 12_000)]  # is not monotone
        assert largest_side(method, True, budget) == max(n + 2 for n, b in enumerate(need) if b <= budget)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["bench", "paper", "--methods", ",", "--n", "2"], ["--methods"]),
        (["bench", "paper", "--maps", "nonexistent-map", "--n", "2", "--methods", "fmm"], ["--maps"]),
    ],
)
def test_bench_options_that_cannot_be_honoured_are_refused_up_front(argv, words, folder):
    out = folder / f"bench{abs(hash(tuple(argv))) % 10**6}"
    refused([*argv, "--out", str(out)], *words)
    assert not out.exists()


def test_bench_out_naming_a_file_is_refused_before_the_bench(folder):
    f = folder / "a-file"
    f.write_text("x")
    refused(["bench", "paper", "--n", "2", "--methods", "fmm", "--out", str(f)], str(f))
    assert f.read_text() == "x"


# ----------------------------------------------------------------------------------------------- fuzzed readers
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20,
)
SIDECAR_KEYS = st.sampled_from(["crs", "transform", "metres_per_px", "scenario", "bbox", "source", "other"])


@FUZZ
@given(st.dictionaries(SIDECAR_KEYS, JSON_VALUES | st.fixed_dictionaries(
    {"start": JSON_VALUES, "goal": JSON_VALUES, "goal_half": JSON_VALUES})))  # fmt: skip
def test_any_sidecar_reads_or_is_a_map_error(tmp_path_factory, meta):
    from usvnav.maps.io import read_sidecar

    path = tmp_path_factory.mktemp("sc") / "m.json"
    path.write_text(json.dumps(meta))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            read_sidecar(path)
        except MapError as exc:
            assert "\n" not in str(exc) and str(path) in str(exc)


@FUZZ
@given(st.lists(st.lists(st.one_of(st.floats(), st.integers(-5, 5), st.just("x")), min_size=0, max_size=5),
                max_size=8), st.sampled_from(["x,y,u,v", "lat,lon,u,v", "u,v", ""]))  # fmt: skip
def test_any_current_csv_reads_or_is_a_current_error(tmp_path_factory, rows, header):
    from usvnav.sea.currents import CurrentError, load_gridded

    path = tmp_path_factory.mktemp("cur") / "c.csv"
    path.write_text("\n".join([header, *(",".join(map(str, r)) for r in rows)]))
    grid = OccupancyGrid(np.zeros((20, 20), bool), "open")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            field = load_gridded(path, grid)
        except CurrentError as exc:
            assert "\n" not in str(exc)
        else:
            u, v = field.velocity(np.array([5.0]), np.array([5.0]))
            assert np.isfinite(u).all() and np.isfinite(v).all()


@FUZZ
@given(st.binary(max_size=300), st.sampled_from([".npy", ".png"]))
def test_any_bytes_as_a_map_file_read_or_are_a_map_error(tmp_path_factory, data, suffix):
    from usvnav.maps.io import load_map_file

    path = tmp_path_factory.mktemp("mapbytes") / f"m{suffix}"
    header = b"\x93NUMPY\x01\x00" if suffix == ".npy" else b"\x89PNG\r\n\x1a\n"
    path.write_bytes(header + data if data[:1] != b"!" else data)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            load_map_file(path)
        except MapError as exc:
            assert "\n" not in str(exc)


@FUZZ
@given(st.lists(st.tuples(st.floats(-3, 3) | st.just(float("nan")), st.floats(49, 52) | st.just(float("inf"))),
                max_size=6))  # fmt: skip
def test_any_polygon_ring_is_rasterised_or_a_map_error(tmp_path_factory, ring):
    from usvnav.maps.chart import read_land

    path = tmp_path_factory.mktemp("chart") / "c.geojson"
    closed = [list(p) for p in ring] + ([list(ring[0])] if ring else [])
    path.write_text(polygon_geojson(closed))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # GDAL's own notes on a broken file go to its log
        try:
            read_land(path, 32630)
        except MapError as exc:
            assert "\n" not in str(exc)


def test_a_npy_holding_a_pickle_or_a_huge_header_is_refused(folder):
    """Two crafted files the fuzzer would rarely draw: an object array (a pickle) and a header claiming 10^12
    cells (must be refused without allocating)."""
    np.save(folder / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    refused(["maps", "show", str(folder / "obj.npy")], "obj.npy")
    header = "{'descr': '|b1', 'fortran_order': False, 'shape': (1000000, 1000000), }"
    header += " " * (63 - len(header) % 64) + "\n"
    (folder / "huge.npy").write_bytes(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode())
    refused(["maps", "show", str(folder / "huge.npy")], "huge.npy")


@pytest.fixture(scope="module")
def plan_file(small_map, folder) -> Path:
    path = folder / "plan.json"
    assert run(["plan", "fmm", "--map", str(small_map), "--json", str(path)])[0] == 0
    return path


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda d: d["vessels"][0]["path"].__setitem__(1, [1, "x", 2]), ["$.vessels[0].path[1][1]"]),
        (lambda d: d["metrics"].__setitem__("path_length_px", "long"), ["$.metrics.path_length_px"]),
        (lambda d: d.pop("success"), ["'success' is a required property"]),
    ],
)
def test_a_malformed_plan_file_is_refused_by_export_with_where(edit, words, plan_file, folder):
    doc = json.loads(plan_file.read_text())
    edit(doc)
    bad = folder / f"bad{abs(hash(str(words))) % 10**6}.json"
    bad.write_text(json.dumps(doc))
    refused(["export", str(bad), "--csv", str(folder / "x.csv")], str(bad), *words)
    assert not (folder / "x.csv").exists()


@pytest.mark.parametrize(
    "text, words",
    [
        ('{"kind": "plan", "vessels": [1], "x": NaN}', ["NaN is not a JSON number"]),
        ("[" * 100_000 + "]" * 100_000, ["not a plan JSON"]),
        ("\x00\x01", ["not a plan JSON"]),
    ],
)
def test_a_file_that_is_no_plan_json_is_refused_by_export(text, words, folder):
    bad = folder / f"nojson{abs(hash(text)) % 10**6}.json"
    bad.write_text(text)
    refused(["export", str(bad), "--csv", str(folder / "y.csv")], *words)


@pytest.mark.parametrize(
    "config, words",
    [
        ("{", ["config.json"]),
        ('{"format": 2, "kind": "single"}', ["section"]),
        ("[]", ["config.json"]),
    ],
)
def test_a_run_with_a_broken_config_is_refused_by_eval_plot_and_export(config, words, folder):
    run_dir = folder / f"run{abs(hash(config)) % 10**6}"
    run_dir.mkdir()
    (run_dir / "config.json").write_text(config)
    for argv in (["eval", str(run_dir)], ["plot", str(run_dir)], ["export", str(run_dir), "--csv", "z.csv"]):
        refused(argv, *words)


@pytest.mark.parametrize("suffix", [".nc", ".gpkg", ".geojson", ".shp"])
def test_garbage_in_a_binary_format_is_one_line(suffix, folder, small_map):
    bad = folder / f"garbage{suffix}"
    bad.write_bytes(b"\x89HDF\r\n\x1a\n" + os.urandom(200))
    if suffix == ".nc":
        refused(["plan", "time-optimal", "--map", str(small_map), "--current", f"file:{bad}"], str(bad))
    else:
        refused(["maps", "build", "g", "--source", str(bad), "--bbox", "50.6", "50.8", "-2.0", "-1.8", "--out",
                 str(folder / "g")], str(bad))  # fmt: skip


def test_outputs_never_overwrite_the_inputs_or_each_other(small_map, folder):
    sidecar = small_map.with_suffix(".json")
    before = (small_map.read_bytes(), sidecar.read_bytes())
    refused(["plan", "fmm", "--map", str(small_map), "--json", str(sidecar)], "would overwrite the input")
    refused(["maps", "show", str(small_map), "--npy", str(small_map)], "would overwrite the input")
    refused(["maps", "show", str(small_map), "--png", str(folder / "c.png"), "--figure", str(folder / "c.png")],
            "would overwrite --png")  # fmt: skip
    refused(["maps", "show", str(small_map), "--png", str(folder / "c.json")], "must end in .png")
    refused(["plan", "fmm", "--map", str(small_map), "--export-gpx", str(folder / "r.gpx")], "not georeferenced")
    assert (small_map.read_bytes(), sidecar.read_bytes()) == before
    assert not (folder / "c.png").exists() and not (folder / "c.json").exists()


def test_a_start_in_the_goal_still_checks_what_the_plan_would_load(small_map):
    base = ["--map", str(small_map), "--start", "8", "8", "0", "--goal", "8", "8"]
    refused(["plan", "rl", *base, "--policy", "/nonexistent/run"], "not found")
    refused(["plan", "time-optimal", *base, "--current", "garbage:1"], "unknown kind")


def test_a_start_in_the_goal_exports_nothing_and_says_so(folder):
    rc, _, _ = run(
        [
            "plan",
            "fmm",
            "--map",
            "poole",
            "--start-geo",
            "50.6677",
            "-1.9257",
            "296.8",
            "--goal-geo",
            "50.6677",
            "-1.9257",
            "--export-gpx",
            str(folder / "s.gpx"),
            "--export-csv",
            str(folder / "s.csv"),
        ]
    )
    assert rc == 0 and not (folder / "s.gpx").exists() and not (folder / "s.csv").exists()


def test_a_current_field_that_misses_the_map_is_refused(folder):
    path = folder / "far.csv"
    path.write_text("lat,lon,u,v\n0,170,1,0\n0,171,1,0\n1,170,1,0\n1,171,1,0\n")
    refused(["plan", "time-optimal", "--map", "poole", "--current", f"file:{path}"], "does not overlap map 'poole'")


def test_a_chart_is_read_by_its_content_not_its_name(folder):
    """Polygons inside a GeometryCollection are land; an unknown CRS is refused in a GeoJSON of any name."""
    from usvnav.maps.chart import read_land

    ring = [[-1.9, 50.68], [-1.92, 50.70], [-1.95, 50.72], [-1.9, 50.68]]
    gc = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": {
        "type": "GeometryCollection", "geometries": [{"type": "Polygon", "coordinates": [ring]},
                                                     {"type": "Point", "coordinates": [-1.9, 50.7]}]}}]}  # fmt: skip
    (folder / "gc.geojson").write_text(json.dumps(gc))
    (folder / "plain.geojson").write_text(polygon_geojson(ring))
    assert read_land(folder / "gc.geojson", 32630).area == pytest.approx(
        read_land(folder / "plain.geojson", 32630).area
    )
    (folder / "crs.txt").write_text(polygon_geojson(ring, "EPSG:999999"))
    with pytest.raises(MapError, match="unknown CRS 'EPSG:999999'"):
        read_land(folder / "crs.txt", 32630)
