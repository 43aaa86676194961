"""Georeferenced outputs of an evaluated run: GeoJSON, an ArduPilot / QGroundControl mission, CSV.

Works from the eval JSON (``usvnav eval``) of a run on a georeferenced map: every path point gets latitude and
longitude through the map's sidecar transform and CRS (``pyproj``). The mission file is the ``QGC WPL 110`` text
format that ArduRover boats and QGroundControl read: line 0 is the home position (the start), then one
``MAV_CMD_NAV_WAYPOINT`` (16) per path point, frame 3 (global, relative altitude), altitude 0, its yaw (param 4)
the true course sailed into it; with a speed, a ``MAV_CMD_DO_CHANGE_SPEED`` (178) after home. GPX 1.1 (a route of
route points, what chart plotters and OpenCPN import) is written by gpxpy.

Every bearing exported is true (clockwise from true north): the forward azimuth on the WGS84 ellipsoid from each
point to the next (pyproj's ``Geod``), so the grid convergence of the map's projection is in it.

For a heading autopilot the CSV carries, per path point, the command of the step that leaves it: the heading to
steer (``cmd_heading_deg``, the map frame's counter-clockwise from east, and ``cmd_course_deg``, clockwise from
true north on a georeferenced map, from the map's grid north otherwise) and the turn to it, with the time the
point is reached (``time_s`` at a given speed; the step number always).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.io import atomic_write_bytes, json_bytes
from usvnav.maps.grid import MapError, OccupancyGrid

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_DO_CHANGE_SPEED = 178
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
                    "true_courses_deg": true_courses(v["lat_lon"]),
                    **({"times_s": [t - v["time_s"][0] for t in v["time_s"]]} if "time_s" in v else {}),
                },
            }
        )
    return {"type": "FeatureCollection", "features": features}


def true_courses(lat_lon: list[list[float]]) -> list[float]:
    """(K - 1,) the true course (deg clockwise from true north, [0, 360)) of each leg between consecutive points
    ``[[lat, lon], ...]``: WGS84 forward azimuths (pyproj)."""
    import pyproj

    ll = np.asarray(lat_lon, np.float64).reshape(-1, 2)
    if len(ll) < 2:
        return []
    az = pyproj.Geod(ellps="WGS84").inv(ll[:-1, 1], ll[:-1, 0], ll[1:, 1], ll[1:, 0])[0]
    return [float(a) % 360.0 for a in np.atleast_1d(az)]


def course_deg(heading_rad: float) -> float:
    """A map-frame heading (rad, counter-clockwise from east) as a course (deg, clockwise from grid north)."""
    return float((90.0 - np.degrees(heading_rad)) % 360.0)


def gpx_route(result: dict[str, Any], name: str | None = None, depart: Any = None) -> str:
    """GPX 1.1 text (gpxpy) of the first vessel's path as a route (``rte``) of route points, each named by its
    number, with the true course into it (``<course>`` is GPX 1.0's; the comment carries it) and, from a
    ``depart`` datetime (UTC) of a timed route, the time it is reached."""
    import datetime as dt

    import gpxpy.gpx

    _require_geo(result)
    v = result["vessels"][0]
    courses = [None, *true_courses(v["lat_lon"])]
    doc = gpxpy.gpx.GPX()
    doc.creator = "usvnav"
    route = gpxpy.gpx.GPXRoute(name=name or f"{result['map']} {result.get('method', '')}".strip())
    times = v.get("time_s")
    for k, (lat, lon) in enumerate(v["lat_lon"]):
        when = depart + dt.timedelta(seconds=times[k] - times[0]) if depart is not None and times else None
        point = gpxpy.gpx.GPXRoutePoint(lat, lon, time=when, name=f"WP{k:03d}")
        if courses[k] is not None:
            point.comment = f"true course {courses[k]:.1f} deg"
        route.points.append(point)
    doc.routes.append(route)
    return doc.to_xml(version="1.1")


def _item(i: int, frame: int, command: int, params: list[float], lat: float, lon: float) -> str:
    p = [f"{v:g}" for v in params]
    return "\t".join(
        [str(i), str(int(i == 0)), str(frame), str(command), *p, f"{lat:.8f}", f"{lon:.8f}", "0.000000", "1"]
    )


def qgc_wpl(lat_lon: list[list[float]], speed_mps: float | None = None) -> str:
    """``QGC WPL 110`` mission text: home (the start), a speed command if ``speed_mps`` is given, then a waypoint
    per point with the true course sailed into it as its yaw (:func:`true_courses`)."""
    lines = ["QGC WPL 110"]
    items: list[tuple[int, int, list[float], float, float]] = []
    courses = [0.0, *true_courses(lat_lon)]
    for k, (lat, lon) in enumerate(lat_lon):
        yaw = round(courses[k], 3)
        frame = MAV_FRAME_GLOBAL if k == 0 else MAV_FRAME_GLOBAL_RELATIVE_ALT
        items.append((frame, MAV_CMD_NAV_WAYPOINT, [0, 0, 0, yaw], lat, lon))
        if k == 0 and speed_mps is not None:  # ground speed (type 1), throttle unchanged (-1)
            items.append((MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_DO_CHANGE_SPEED, [1, speed_mps, -1, 0], 0.0, 0.0))
    for i, (frame, command, params, lat, lon) in enumerate(items):
        lines.append(_item(i, frame, command, params, lat, lon))
    return "\n".join(lines) + "\n"


def path_csv(result: dict[str, Any], metres_per_px: float, speed_mps: float | None = None) -> str:
    """The route as CSV: px and heading always; metres where the map has a scale (``metres_per_px`` other than
    1, or a georeference), latitude and longitude where it is georeferenced (no column of NaN or of px called
    metres); then the autopilot's command of the step leaving each point (empty at the last): the heading to
    steer, as map heading and course (true on a georeferenced map, grid otherwise), and the turn to it; and the
    time each point is reached, in steps and, at a constant ``speed_mps``, in seconds (without one, a timed plan's
    own times from departure)."""
    georef = all("lat_lon" in v for v in result["vessels"])
    metres = georef or metres_per_px != 1.0
    planned = speed_mps is None and all("time_s" in v for v in result["vessels"])  # a timed plan's own times
    timed = speed_mps is not None or planned
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        ["vessel", "point", "x_px", "y_px", "phi_rad", *(["x_m", "y_m"] if metres else []), *(["lat", "lon"] * georef),
         "step", *(["time_s"] if timed else []), "cmd_heading_deg", "cmd_course_deg", "cmd_turn_deg",
         *(["cmd_speed_mps"] if speed_mps is not None else [])]
    )  # fmt: skip
    for v in result["vessels"]:
        path = np.asarray(v["path"], np.float64)
        true = true_courses(v["lat_lon"]) if georef else None
        dist = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path[:, :2], axis=0).T))]) * metres_per_px
        for i, (x, y, phi) in enumerate(path):
            row = [v["name"], i, f"{x:.3f}", f"{y:.3f}", f"{phi:.6f}"]
            if metres:
                row += [f"{x * metres_per_px:.2f}", f"{y * metres_per_px:.2f}"]
            if georef:
                row += [f"{c:.8f}" for c in v["lat_lon"][i]]
            row.append(i)
            if planned:
                row.append(f"{v['time_s'][i] - v['time_s'][0]:.2f}")
            elif timed:
                assert speed_mps is not None
                row.append(f"{dist[i] / speed_mps:.2f}")
            if i + 1 < len(path):
                nxt = path[i + 1, 2]
                turn = np.degrees(np.remainder(nxt - phi + np.pi, 2 * np.pi) - np.pi)
                course = true[i] if true is not None else course_deg(nxt)
                row += [f"{np.degrees(nxt):.3f}", f"{course:.3f}", f"{turn:.3f}"]
                row += [f"{speed_mps:g}"] if speed_mps is not None else []
            else:
                row += ["", "", ""] + ([""] if speed_mps is not None else [])
            w.writerow(row)
    return buf.getvalue()


def export(
    result: dict[str, Any],
    metres_per_px: float,
    geojson_path: Path | None = None,
    waypoints_path: Path | None = None,
    csv_path: Path | None = None,
    speed_mps: float | None = None,
    gpx_path: Path | None = None,
) -> list[Path]:
    """Write the requested files; a formation's mission is one file per vessel (``NAME-<vessel>.waypoints``).
    ``speed_mps``: the vessel's speed, for the times in the CSV and the mission's speed command."""
    written = []
    if geojson_path is not None:
        atomic_write_bytes(geojson_path, json_bytes(geojson(result), indent=1))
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
            atomic_write_bytes(path, qgc_wpl(v["lat_lon"], speed_mps).encode())
            written.append(path)
    if csv_path is not None:
        atomic_write_bytes(csv_path, path_csv(result, metres_per_px, speed_mps).encode())
        written.append(csv_path)
    if gpx_path is not None:
        atomic_write_bytes(gpx_path, gpx_route(result).encode())
        written.append(gpx_path)
    return written
