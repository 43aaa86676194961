"""Real coastlines: rasterise land from the shoreline data roaring-landmask ships, on a square metric grid.

The grid is the UTM zone of the bounding box's centre (``pyproj``); its square covers the requested latitude /
longitude box (the longer side sets the extent) with ``size`` x ``size`` pixels, and every pixel centre is asked
"land?" of GSHHG full resolution (default) or of the OpenStreetMap land polygons that roaring-landmask also
ships. The sidecar JSON carries the georeference (docs/guide/maps.md): ``crs``, ``transform`` (GDAL
order, for the PNG's pixel corners, row 0 = north), ``metres_per_px``, ``bbox``, ``source``.

Needs the optional extra: ``pip install "usvnav[harbour]"`` (roaring-landmask, about 100 MB, and pyproj). Shipped
presets (``portsmouth``, ``plymouth``) are small PNG + JSON files and load without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.maps.grid import MapError, OccupancyGrid, Scenario

MAX_EXTENT_M = 200_000.0
"""Largest square side (m) the builder accepts; UTM distortion and the data's resolution make more meaningless."""
MIN_METRES_PER_PX = 1.0
"""Finer grids than 1 m/px are finer than any shoreline here."""

SOURCES: dict[str, dict[str, str]] = {
    "gshhg": {
        "dataset": "GSHHG full resolution (Global Self-consistent, Hierarchical, High-resolution Geography), "
        "via roaring-landmask",
        "citation": "Wessel, P., and W. H. F. Smith (1996), A global, self-consistent, hierarchical, "
        "high-resolution shoreline database, J. Geophys. Res., 101(B4), 8741-8743",
        "licence": "LGPL-3.0-or-later (GSHHG)",
    },
    "osm": {
        "dataset": "OpenStreetMap land polygons (osmdata.openstreetmap.de), via roaring-landmask",
        "citation": "OpenStreetMap contributors",
        "licence": "ODbL-1.0, (c) OpenStreetMap contributors",
    },
}

_MASKS: dict[str, Any] = {}


def require_extra() -> None:
    """A clear error naming what to install when the harbour extra is missing."""
    import importlib.util

    missing = [m for m in ("roaring_landmask", "pyproj") if importlib.util.find_spec(m) is None]
    if missing:
        raise MapError(
            f"building harbour maps needs {', '.join(missing)}: pip install 'usvnav[harbour]' "
            "(roaring-landmask and pyproj)"
        )


def landmask(source: str = "gshhg") -> Any:
    """The roaring-landmask mask of a source, loaded once (about 7 s here)."""
    require_extra()
    return _landmask(source)


def _landmask(source: str) -> Any:
    from roaring_landmask import LandmaskProvider, RoaringLandmask

    if source not in _MASKS:
        provider = LandmaskProvider.Gshhg if source == "gshhg" else LandmaskProvider.Osm
        _MASKS[source] = RoaringLandmask.new_with_provider(provider)
    return _MASKS[source]


def utm_epsg(lat: float, lon: float) -> int:
    """EPSG code of the WGS 84 / UTM zone containing (lat, lon)."""
    zone = int(math.floor((lon + 180.0) / 6.0)) % 60 + 1
    return (32600 if lat >= 0 else 32700) + zone


@dataclass(frozen=True)
class BBox:
    """A latitude/longitude box in degrees (WGS 84)."""

    lat_min: float
    lat_max: float
    lon_min: float
    lon_max: float

    def validate(self) -> None:
        vals = (self.lat_min, self.lat_max, self.lon_min, self.lon_max)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in vals):
            raise MapError(f"bbox values must be finite numbers, got {vals}")
        if not (-80.0 <= self.lat_min and self.lat_max <= 84.0):
            raise MapError(f"bbox latitudes must lie in [-80, 84] (UTM), got {self.lat_min}..{self.lat_max}")
        if not (-180.0 <= self.lon_min and self.lon_max <= 180.0):
            raise MapError(f"bbox longitudes must lie in [-180, 180], got {self.lon_min}..{self.lon_max}")
        if self.lat_min >= self.lat_max:
            raise MapError(f"bbox is inverted or empty: LAT_MIN {self.lat_min} must be below LAT_MAX {self.lat_max}")
        if self.lon_min >= self.lon_max:
            raise MapError(f"bbox is inverted or empty: LON_MIN {self.lon_min} must be below LON_MAX {self.lon_max}")

    def as_json(self) -> dict[str, float]:
        return {"lat_min": self.lat_min, "lat_max": self.lat_max, "lon_min": self.lon_min, "lon_max": self.lon_max}


class Georef:
    """World px <-> projected metres <-> latitude/longitude for a georeferenced grid."""

    def __init__(self, meta: dict[str, Any], height: int) -> None:
        import pyproj

        a, b, c, d, e, f = (float(v) for v in meta["transform"])
        self.a, self.b, self.c, self.d, self.e, self.f = a, b, c, d, e, f
        self.height = height
        crs = pyproj.CRS.from_user_input(meta["crs"])
        self._to_geo = pyproj.Transformer.from_crs(crs, 4326, always_xy=True)
        self._from_geo = pyproj.Transformer.from_crs(4326, crs, always_xy=True)

    def px_to_lonlat(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """World px (origin south-west, y up) to (lon, lat) degrees."""
        col = np.asarray(x, np.float64)
        row = self.height - np.asarray(y, np.float64)  # image rows count from the north edge
        mx = self.a * col + self.b * row + self.c
        my = self.d * col + self.e * row + self.f
        lon, lat = self._to_geo.transform(mx, my)
        return np.asarray(lon), np.asarray(lat)

    def true_bearing(self, x: NDArray[np.float64], y: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray:
        """The true bearing (deg clockwise from true north, [0, 360)) of the map heading ``phi`` (rad,
        counter-clockwise from the map's +x) at world px ``(x, y)``: the forward azimuth on the WGS84 ellipsoid
        (pyproj's ``Geod``) of a step of 1/100 px along it, so the grid convergence of the map's projection is
        in it."""
        import pyproj

        x, y, phi = np.broadcast_arrays(*(np.asarray(v, np.float64) for v in (x, y, phi)))
        lon0, lat0 = self.px_to_lonlat(x, y)
        lon1, lat1 = self.px_to_lonlat(x + 0.01 * np.cos(phi), y + 0.01 * np.sin(phi))
        az = pyproj.Geod(ellps="WGS84").inv(lon0, lat0, lon1, lat1)[0]
        return np.asarray(np.mod(az, 360.0))

    def heading_of_true(self, x: float, y: float, bearing_deg: float) -> float:
        """The map heading (rad, counter-clockwise from +x) of a true bearing at world px ``(x, y)``: grid north's
        own true bearing there (the grid convergence) taken off."""
        north = float(self.true_bearing(np.array([x]), np.array([y]), np.array([math.pi / 2]))[0])
        return math.remainder(math.radians(90.0 - (bearing_deg - north)), 2 * math.pi)

    def lonlat_to_px(self, lon: NDArray[np.float64], lat: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        mx, my = self._from_geo.transform(np.asarray(lon, np.float64), np.asarray(lat, np.float64))
        det = self.a * self.e - self.b * self.d
        col = (self.e * (mx - self.c) - self.b * (my - self.f)) / det
        row = (-self.d * (mx - self.c) + self.a * (my - self.f)) / det
        return np.asarray(col), self.height - np.asarray(row)


def build_harbour(
    name: str, bbox: BBox, size: int = 500, source: str = "gshhg", licence: str | None = None
) -> OccupancyGrid:
    """Rasterise the coastline inside ``bbox`` onto a ``size`` x ``size`` UTM grid (see the module docstring).
    ``source``: ``gshhg``, ``osm``, or the path of a chart file of land polygons (:mod:`usvnav.maps.chart`; its
    ``licence`` is recorded in the sidecar)."""
    bbox.validate()
    chart = None if source in SOURCES else Path(source)
    if chart is not None and chart.suffix == "":
        raise MapError(f"unknown coastline source {source!r}; use one of {', '.join(SOURCES)} or a chart file")
    if isinstance(size, bool) or not isinstance(size, int) or not 16 <= size <= 8000:
        raise MapError(f"--size must be an integer in 16..8000 px, got {size!r}")
    import pyproj

    lat_c, lon_c = (bbox.lat_min + bbox.lat_max) / 2, (bbox.lon_min + bbox.lon_max) / 2
    epsg = utm_epsg(lat_c, lon_c)
    fwd = pyproj.Transformer.from_crs(4326, epsg, always_xy=True)
    lons = np.array([bbox.lon_min, bbox.lon_max, bbox.lon_min, bbox.lon_max, lon_c, lon_c])
    lats = np.array([bbox.lat_min, bbox.lat_min, bbox.lat_max, bbox.lat_max, bbox.lat_min, bbox.lat_max])
    mx, my = fwd.transform(lons, lats)
    extent = float(max(np.ptp(mx), np.ptp(my)))
    if extent > MAX_EXTENT_M:
        raise MapError(f"bbox spans {extent / 1000:.0f} km, more than the {MAX_EXTENT_M / 1000:.0f} km one grid allows")
    mpp = extent / size
    if mpp < MIN_METRES_PER_PX:
        raise MapError(f"bbox is too small for {size} px ({mpp:.2f} m/px; at least {MIN_METRES_PER_PX:g} m/px)")
    cx, cy = float(mx.min() + mx.max()) / 2, float(my.min() + my.max()) / 2
    left, top = cx - extent / 2, cy + extent / 2
    transform = [mpp, 0.0, left, 0.0, -mpp, top]
    if chart is not None:
        from usvnav.maps.chart import chart_land, chart_source

        land = chart_land(chart, epsg, transform, size)
        provenance = chart_source(chart, licence)
        source = chart.name
    else:
        cols, rows = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
        inv = pyproj.Transformer.from_crs(epsg, 4326, always_xy=True)
        lon, lat = inv.transform(left + cols * mpp, top - rows * mpp)
        require_extra()
        land = np.asarray(_landmask(source).contains_many(lon.ravel(), lat.ravel()), bool).reshape(size, size)
        provenance = {**SOURCES[source], "provider": source}
    if land.all():
        raise MapError(f"bbox {bbox.as_json()} is all land in {source}: nothing to navigate")
    if not land.any():
        raise MapError(f"bbox {bbox.as_json()} is all water in {source}: no coastline to plan around")
    meta = {
        "crs": f"EPSG:{epsg}",
        "transform": transform,
        "metres_per_px": mpp,
        "bbox": bbox.as_json(),
        "size": size,
        "source": provenance,
    }
    return OccupancyGrid(land[::-1].copy(), name, None, mpp, meta)


def lat_lon_text(lat: float, lon: float) -> str:
    """A position as a chart reads it: ``50.7891 N 1.1080 W``."""
    return f"{abs(lat):.4f} {'N' if lat >= 0 else 'S'} {abs(lon):.4f} {'E' if lon >= 0 else 'W'}"


def geo_scenario(
    grid: OccupancyGrid, start: tuple[float, float, float], goal: tuple[float, float], goal_half_m: float
) -> Scenario:
    """A scenario from ``(lat, lon, true bearing in degrees clockwise from true north)`` and ``(lat, lon)``, the
    goal area half-size in metres. The bearing becomes the world-frame heading through the grid convergence at the
    start (:meth:`Georef.heading_of_true`)."""
    if grid.georef is None:
        raise MapError(f"map {grid.name!r} is not georeferenced")
    g = Georef(grid.georef, grid.height)
    sx, sy = g.lonlat_to_px(np.array([start[1]]), np.array([start[0]]))
    gx, gy = g.lonlat_to_px(np.array([goal[1]]), np.array([goal[0]]))
    phi = g.heading_of_true(float(sx[0]), float(sy[0]), float(start[2]))
    return Scenario((float(sx[0]), float(sy[0]), phi), (float(gx[0]), float(gy[0])), goal_half_m / grid.metres_per_px)


@dataclass(frozen=True)
class HarbourPreset:
    """A shipped harbour map: the builder's inputs and the mission in latitude/longitude."""

    name: str
    description: str
    bbox: BBox
    start: tuple[float, float, float]
    """(lat, lon, bearing deg clockwise from north). The shipped presets' sidecars hold their missions in px,
    built when bearings were taken from grid north; a map built now reads the bearing as true."""
    goal: tuple[float, float]
    """(lat, lon)."""
    goal_half_m: float
    size: int = 500
    source: str = "gshhg"


HARBOUR_PRESETS: dict[str, HarbourPreset] = {
    p.name: p
    for p in (
        HarbourPreset(
            "portsmouth",
            "Portsmouth Harbour, its narrow entrance and the approach from the Solent (Fig. 16)",
            BBox(50.765, 50.835, -1.165, -1.065),
            start=(50.76852, -1.11623, 0.0),
            goal=(50.82578, -1.11393),
            goal_half_m=240.0,
        ),
        HarbourPreset(
            "plymouth",
            "Plymouth Sound with the breakwater (Fig. 17)",
            BBox(50.315, 50.370, -4.200, -4.110),
            start=(50.31802, -4.14896, 0.0),
            goal=(50.35074, -4.14974),
            goal_half_m=200.0,
        ),
        # Held-out harbours of the generalist (never trained on): bay -> entrance -> harbour, a long estuary, and
        # a wide haven with inlets.
        HarbourPreset(
            "poole",
            "Poole Bay, the Sandbanks entrance and Poole Harbour with its islands",
            BBox(50.655, 50.735, -2.06, -1.90),
            start=(50.66773, -1.92573, 296.0),
            goal=(50.69520, -2.01244),
            goal_half_m=230.0,
        ),
        HarbourPreset(
            "falmouth",
            "Falmouth Bay and the Carrick Roads estuary",
            BBox(50.120, 50.215, -5.10, -4.97),
            start=(50.12297, -5.01819, 354.0),
            goal=(50.19663, -5.03373),
            goal_half_m=220.0,
        ),
        HarbourPreset(
            "milford-haven",
            "The approach to Milford Haven and the Haven itself",
            BBox(51.655, 51.735, -5.20, -4.98),
            start=(51.63842, -5.15429, 59.0),
            goal=(51.69513, -5.01382),
            goal_half_m=310.0,
        ),
    )
}


def build_preset(name: str) -> OccupancyGrid:
    """Rebuild a shipped preset from its bounding box (needs the harbour extra)."""
    p = HARBOUR_PRESETS[name]
    grid = build_harbour(p.name, p.bbox, p.size, p.source)
    return with_geo_scenario(grid, p.start, p.goal, p.goal_half_m)


def with_geo_scenario(
    grid: OccupancyGrid, start: tuple[float, float, float], goal: tuple[float, float], goal_half_m: float
) -> OccupancyGrid:
    """The grid with a mission given in latitude/longitude (kept in the sidecar as ``scenario_geo``)."""
    from usvnav.maps.generate import check_scenario

    sc = geo_scenario(grid, start, goal, goal_half_m)
    check_scenario(grid, sc)
    meta = dict(grid.georef or {})
    meta["scenario_geo"] = {
        "start_lat_lon_bearing_deg": list(start),
        "goal_lat_lon": list(goal),
        "goal_half_m": goal_half_m,
    }
    return OccupancyGrid(grid.occ, grid.name, sc, grid.metres_per_px, meta)
