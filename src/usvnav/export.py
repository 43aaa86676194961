"""Georeferenced outputs of an evaluated run: GeoJSON, an ArduPilot / QGroundControl mission, CSV.

Works from the eval JSON (``usvnav eval``) of a run on a georeferenced map: every path point gets latitude and
longitude through the map's sidecar transform and CRS (``pyproj``). The mission file is the ``QGC WPL 110`` text
format that ArduRover boats and QGroundControl read: line 0 is the home position (the start), then one
``MAV_CMD_NAV_WAYPOINT`` (16) per path point, frame 3 (global, relative altitude), altitude 0.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.io import atomic_write_bytes
from usvnav.maps.grid import MapError, OccupancyGrid

MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3


def add_lat_lon(result: dict[str, Any], grid: OccupancyGrid) -> dict[str, Any]:
    """Add ``lat_lon`` ([[lat, lon], ...]) to every vessel and lengths in metres, for a georeferenced map."""
    if grid.georef is None or "transform" not in grid.georef or "crs" not in grid.georef:
        return result
    from usvnav.maps.harbour import Georef

    g = Georef(grid.georef, grid.height)
    for v in result["vessels"]:
        p = np.asarray(v["path"], np.float64)
        lon, lat = g.px_to_lonlat(p[:, 0], p[:, 1])
        v["lat_lon"] = [[float(a), float(b)] for a, b in zip(lat, lon)]
        seg = np.hypot(*np.diff(p[:, :2], axis=0).T)
        v["length_m"] = float(seg.sum() * grid.metres_per_px)
    result["crs"] = grid.georef["crs"]
    return result


def _require_geo(result: dict[str, Any]) -> None:
    if not all("lat_lon" in v for v in result["vessels"]):
        raise MapError(f"map {result.get('map')!r} is not georeferenced: nothing to export in latitude/longitude")


def geojson(result: dict[str, Any]) -> dict[str, Any]:
    """A FeatureCollection with one LineString per vessel (coordinates lon, lat as GeoJSON requires)."""
    _require_geo(result)
    features = []
    for v in result["vessels"]:
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": [[lon, lat] for lat, lon in v["lat_lon"]]},
                "properties": {
                    "name": v["name"],
                    "length_m": v.get("length_m"),
                    "map": result["map"],
                    "success": result["success"],
                    "collision": result["collision"],
                },
            }
        )
    return {"type": "FeatureCollection", "features": features}


def qgc_wpl(lat_lon: list[list[float]]) -> str:
    """``QGC WPL 110`` mission text: home (the start) then a waypoint per point."""
    lines = ["QGC WPL 110"]
    for i, (lat, lon) in enumerate(lat_lon):
        frame = MAV_FRAME_GLOBAL if i == 0 else MAV_FRAME_GLOBAL_RELATIVE_ALT
        current = 1 if i == 0 else 0
        lines.append(
            "\t".join(
                [
                    str(i),
                    str(current),
                    str(frame),
                    str(MAV_CMD_NAV_WAYPOINT),
                    "0",
                    "0",
                    "0",
                    "0",
                    f"{lat:.8f}",
                    f"{lon:.8f}",
                    "0.000000",
                    "1",
                ]
            )
        )
    return "\n".join(lines) + "\n"


def path_csv(result: dict[str, Any], metres_per_px: float) -> str:
    """The route as CSV: px and heading always; metres where the map has a scale (``metres_per_px`` other than
    1, or a georeference), latitude and longitude where it is georeferenced (no column of NaN or of px called
    metres)."""
    georef = all("lat_lon" in v for v in result["vessels"])
    metres = georef or metres_per_px != 1.0
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        ["vessel", "point", "x_px", "y_px", "phi_rad", *(["x_m", "y_m"] if metres else []), *(["lat", "lon"] * georef)]
    )
    for v in result["vessels"]:
        for i, (x, y, phi) in enumerate(v["path"]):
            row = [v["name"], i, f"{x:.3f}", f"{y:.3f}", f"{phi:.6f}"]
            if metres:
                row += [f"{x * metres_per_px:.2f}", f"{y * metres_per_px:.2f}"]
            if georef:
                row += [f"{c:.8f}" for c in v["lat_lon"][i]]
            w.writerow(row)
    return buf.getvalue()


def export(
    result: dict[str, Any],
    metres_per_px: float,
    geojson_path: Path | None = None,
    waypoints_path: Path | None = None,
    csv_path: Path | None = None,
) -> list[Path]:
    """Write the requested files; a formation's mission is one file per vessel (``NAME-<vessel>.waypoints``)."""
    written = []
    if geojson_path is not None:
        atomic_write_bytes(geojson_path, (json.dumps(geojson(result), indent=1) + "\n").encode())
        written.append(geojson_path)
    if waypoints_path is not None:
        _require_geo(result)
        vessels = result["vessels"]
        for v in vessels:
            path = (
                waypoints_path
                if len(vessels) == 1
                else waypoints_path.with_name(f"{waypoints_path.stem}-{v['name']}{waypoints_path.suffix}")
            )
            atomic_write_bytes(path, qgc_wpl(v["lat_lon"]).encode())
            written.append(path)
    if csv_path is not None:
        atomic_write_bytes(csv_path, path_csv(result, metres_per_px).encode())
        written.append(csv_path)
    return written
