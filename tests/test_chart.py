"""Bring your own chart: a user's land polygons rasterised on the harbour builder's UTM grid, exactly by
pixel-centre containment; bad files are one line and exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

pyogrio = pytest.importorskip("pyogrio")
shapely = pytest.importorskip("shapely")

from usvnav.maps import load_map  # noqa: E402
from usvnav.maps.harbour import BBox, build_harbour  # noqa: E402

BOX = BBox(50.77, 50.84, -1.16, -1.05)  # Portsmouth: UTM zone 30N
UTM = "EPSG:32630"


def write_chart(path, geoms, crs=UTM, geometry_type="Polygon"):
    wkb = np.array([shapely.to_wkb(g) for g in geoms], dtype=object)
    pyogrio.raw.write(path, wkb, [], [], geometry_type=geometry_type, crs=crs, driver="GPKG")


def crossing_number(poly_xy: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Brute-force point-in-polygon (even-odd rule over the ring's edges)."""
    inside = np.zeros(x.shape, bool)
    for (x1, y1), (x2, y2) in zip(poly_xy, np.roll(poly_xy, -1, axis=0)):
        crosses = (y1 > y) != (y2 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (x < xc)
    return inside


def test_an_analytic_polygon_rasterises_to_exact_pixel_centre_containment(tmp_path):
    import pyproj

    to_utm = pyproj.Transformer.from_crs(4326, UTM, always_xy=True)
    cx, cy = to_utm.transform(-1.105, 50.805)
    ring = np.array([[cx - 2300.3, cy - 1700.9], [cx + 2900.7, cy - 900.1], [cx + 400.2, cy + 2600.6],
                     [cx - 600.4, cy + 300.3], [cx - 2800.8, cy + 1200.2]])  # fmt: skip
    write_chart(tmp_path / "land.gpkg", [shapely.Polygon(ring)])
    grid = build_harbour("mine", BOX, 96, str(tmp_path / "land.gpkg"), "CC0-1.0")
    mpp, left, top = grid.georef["transform"][0], grid.georef["transform"][2], grid.georef["transform"][5]
    cols, rows = np.meshgrid(np.arange(96) + 0.5, np.arange(96) + 0.5)
    expected = crossing_number(ring, left + cols * mpp, top - rows * mpp)[::-1]  # grid row 0 = south
    assert expected.any() and not expected.all()
    np.testing.assert_array_equal(grid.occ, expected)
    assert grid.georef["crs"] == UTM and grid.georef["source"]["licence"] == "CC0-1.0"
    assert len(grid.georef["source"]["sha256"]) == 64


def test_maps_build_from_a_chart_file_writes_the_same_sidecar(tmp_path):
    """The same polygons in WGS84 (GeoJSON) through the command line: the map loads back georeferenced."""
    poly = shapely.Polygon([(-1.16, 50.77), (-1.10, 50.77), (-1.10, 50.80), (-1.16, 50.81)])
    (tmp_path / "land.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": shapely.geometry.mapping(poly)}]}))  # fmt: skip
    r = subprocess.run(
        [sys.executable, "-m", "usvnav.cli", "maps", "build", "mine", "--bbox", "50.77", "50.84", "-1.16", "-1.05",
         "--size", "80", "--source", str(tmp_path / "land.geojson"), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    grid = load_map(tmp_path / "mine.png")
    assert grid.georef["source"]["dataset"] == "user chart land.geojson" and 0.05 < grid.occ.mean() < 0.6


@pytest.mark.filterwarnings("ignore:'crs' was not provided")
@pytest.mark.parametrize("case, needle", [
    ("lines", "no polygons"),
    ("elsewhere", "no land polygon meets the box"),
    ("garbage", "not a readable chart"),
    ("missing", "chart file not found"),
    ("no-crs", "no coordinate reference system"),
])  # fmt: skip
def test_bad_chart_files_are_one_line_and_exit_2(tmp_path, case, needle):
    path = tmp_path / ("land.shp" if case == "no-crs" else "land.gpkg")
    if case == "lines":
        write_chart(path, [shapely.LineString([(600000, 5620000), (610000, 5630000)])], geometry_type="LineString")
    elif case == "elsewhere":
        write_chart(path, [shapely.box(100000, 100000, 110000, 110000)])
    elif case == "garbage":
        path.write_bytes(b"\x00not a geopackage" * 50)
    elif case == "no-crs":
        wkb = np.array([shapely.to_wkb(shapely.box(600000, 5620000, 610000, 5630000))], dtype=object)
        pyogrio.raw.write(path, wkb, [], [], geometry_type="Polygon", crs=None, driver="ESRI Shapefile")
    r = subprocess.run(
        [sys.executable, "-m", "usvnav.cli", "maps", "build", "mine", "--bbox", "50.77", "50.84", "-1.16", "-1.05",
         "--size", "64", "--source", str(path), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and needle in lines[0], r.stderr
    assert not (tmp_path / "mine.png").exists()
