"""A traffic file on a map: the CSV of SPEC section 9 (px and m/s on a map with a scale, WGS84 and knots on a
georeferenced one) or raw AIS NMEA (:mod:`usvnav.traffic.ais`), read into :class:`Targets` in the map's px and
px/s, and checked to stay on water.

Courses in a file are true; on a georeferenced map they are turned into the grid's frame with the projection's
convergence at the target (:meth:`usvnav.maps.harbour.Georef.heading_of_true`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from usvnav.maps.grid import OccupancyGrid
from usvnav.traffic.ais import read_ais
from usvnav.traffic.targets import GEO_COLUMNS, Targets, heading_to_course, read_traffic_csv, traffic_csv_rows

KNOT_MPS = 1852.0 / 3600.0


class TrafficError(ValueError):
    """A traffic file that cannot be used on its map: one line naming the file and the problem."""


def _georef(grid: OccupancyGrid, source: str) -> Any:
    from usvnav.maps.harbour import Georef

    if grid.georef is None:
        raise TrafficError(f"{source} gives latitude/longitude: map {grid.name!r} is not georeferenced (give x, y "
                           "in px with the header id,t_s,x,y,cog_deg,sog_mps)")  # fmt: skip
    return Georef(grid.georef, grid.height)


def _geo_targets(grid: OccupancyGrid, rows: list[tuple[Any, ...]], source: str) -> Targets:
    """Targets from rows ``(id, t_s, lat, lon, cog_deg true, sog_kn)``."""
    geo = _georef(grid, source)
    for ident, _, lat, lon, *_ in rows:
        if not (abs(lat) <= 90 and abs(lon) <= 180):
            raise TrafficError(f"{source}: target {ident} at lat {lat:g}, lon {lon:g} is not a WGS84 position")
    lat, lon = (np.array([r[k] for r in rows], np.float64) for k in (2, 3))
    x, y = geo.lonlat_to_px(lon, lat)
    px_rows = []
    for (ident, t, _, _, cog, sog), xi, yi in zip(rows, x, y, strict=True):
        course = float(heading_to_course(geo.heading_of_true(float(xi), float(yi), float(cog))))
        px_rows.append((ident, t, float(xi), float(yi), course, sog * KNOT_MPS / grid.metres_per_px))
    try:
        return Targets.from_rows(px_rows)
    except ValueError as error:
        raise TrafficError(f"{source}: {error}") from None


def _ais_targets(grid: OccupancyGrid, text: str, source: str) -> Targets:
    reports, names = read_ais(text, source)
    latest: dict[tuple[int, float], tuple[Any, ...]] = {}
    for r in reports:  # a target reporting twice in one second: its last report
        latest[(r.mmsi, r.t_s)] = (names.get(r.mmsi, str(r.mmsi)), r.t_s, r.lat, r.lon, r.cog_deg, r.sog_kn)
    return _geo_targets(grid, list(latest.values()), source)


def read_traffic(path: str | Path | Targets, grid: OccupancyGrid) -> Targets:
    """The targets of a traffic file (or given :class:`Targets`, in px and px/s, returned as they are) on
    ``grid``; :class:`TrafficError` of one line for a file that cannot be read or does not fit the map."""
    if isinstance(path, Targets):
        return path
    source = f"traffic file {path}"
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TrafficError(f"{source} does not exist") from None
    except (UnicodeDecodeError, IsADirectoryError):
        raise TrafficError(f"{source} is not a text file (CSV or AIS NMEA)") from None
    except OSError as error:
        raise TrafficError(f"{source} cannot be read: {error.strerror}") from None
    first = next((line.strip() for line in text.splitlines() if line.strip()), "")
    try:
        if not first:
            raise TrafficError(f"{source} is empty")
        if first.startswith("id"):
            header, rows = traffic_csv_rows(text, source)
            if header == GEO_COLUMNS:
                return _geo_targets(grid, rows, source)
            return read_traffic_csv(text, grid.metres_per_px if grid.has_scale else None, source)
        return _ais_targets(grid, text, source)
    except TrafficError:
        raise
    except ValueError as error:
        raise TrafficError(str(error)) from None


def clip_to_chart(p0: np.ndarray, p1: np.ndarray, w: float, h: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The part of the segment ``p0``-``p1`` on the map ``[0, w) x [0, h)`` (None: none of it)."""
    lo, hi = 0.0, 1.0
    d = p1 - p0
    for k, size in ((0, w), (1, h)):
        for bound, sign in ((0.0, 1.0), (size - 1e-6, -1.0)):
            num, den = sign * (p0[k] - bound), -sign * d[k]
            if den == 0:
                if num < 0:
                    return None
                continue
            s = num / den
            lo, hi = (max(lo, s), hi) if den < 0 else (lo, min(hi, s))
    return (p0 + lo * d, p0 + hi * d) if lo <= hi else None


def check_on_water(targets: Targets, grid: OccupancyGrid, until_s: float, source: str = "traffic") -> None:
    """:class:`TrafficError` if a target touches land from its first row until ``until_s`` s (its rows' track, then
    its last course and speed): exactly, segment by segment (:class:`usvnav.maps.geometry.CollisionRaster`),
    where the track is on the map (off it, a target is simply away)."""
    from usvnav.maps.geometry import CollisionRaster

    raster = CollisionRaster.build(grid, 0)
    _check_near_chart(targets, grid, until_s, source)
    for ident, rows in zip(targets.ids, targets.rows, strict=True):
        times = [float(t) for t in rows[:, 0]] + ([until_s] if until_s > rows[-1, 0] else [])
        pos = targets.positions(np.array(times))[targets.ids.index(ident)]
        for k in range(len(times) - 1 if len(times) > 1 else 1):
            a, b = pos[k], pos[min(k + 1, len(times) - 1)]
            part = clip_to_chart(a, b, grid.width, grid.height)
            if part is None:
                continue
            (x0, y0), (x1, y1) = part
            blocked = raster.move_checks(*(np.array([v]) for v in (x0, y0, x1, y1)))[0][0]
            if blocked:
                when = f"at t_s {times[k]:g}" if len(times) == 1 else f"between t_s {times[k]:g} and {times[k + 1]:g}"
                where = _where(grid, x0, y0)
                raise TrafficError(f"{source}: target {ident} enters land {when} (from {where}): a target must stay "
                                   "on water")  # fmt: skip


def _check_near_chart(targets: Targets, grid: OccupancyGrid, until_s: float, source: str) -> None:
    """:class:`TrafficError` for a target that never comes within one chart diagonal of the chart until
    ``until_s``: it can meet nothing there, and is most likely a mistake (latitude and longitude swapped, px
    from another map)."""
    diagonal = float(np.hypot(grid.width, grid.height))
    for k, (ident, rows) in enumerate(zip(targets.ids, targets.rows, strict=True)):
        t = np.linspace(float(rows[0, 0]), max(float(rows[-1, 0]), until_s), 200)
        p = targets.positions(np.union1d(t, rows[:, 0]))[k]
        off = np.maximum(np.maximum(-p, p - np.array([grid.width, grid.height])), 0.0)  # how far outside, per axis
        gap = float(np.hypot(off[:, 0], off[:, 1]).min())
        if gap > diagonal:
            far = f"{gap * grid.metres_per_px / 1000:.0f} km" if grid.has_scale else f"{gap:.0f} px"
            raise TrafficError(f"{source}: target {ident} stays {far} or more from the map {grid.name!r}: never "
                               "near it (latitude and longitude swapped? x, y of another map?)")  # fmt: skip


def _where(grid: OccupancyGrid, x: float, y: float) -> str:
    if grid.georef is not None:
        from usvnav.maps.harbour import Georef

        lon, lat = Georef(grid.georef, grid.height).px_to_lonlat(np.array([x]), np.array([y]))
        return f"lat {float(lat[0]):.5f}, lon {float(lon[0]):.5f}"
    return f"x {x:.1f}, y {y:.1f} px"
