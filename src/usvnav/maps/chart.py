"""Bring your own chart: land polygons from a user's file (GeoJSON, Shapefile, GeoPackage, anything GDAL reads),
rasterised on the UTM grid of :func:`usvnav.maps.harbour.build_harbour` by pixel-centre containment.

Better data than GSHHG (an OpenStreetMap land-polygon extract, a national coastline, an ENC chart converted with
GDAL's ``ogr2ogr``) gives a better map at the same scale. The file is read with pyogrio (GDAL), its polygons are
reprojected from the file's own CRS to the grid's UTM zone with pyproj and tested at every pixel centre with
shapely (``contains_xy``: a centre on land's interior is land). Lines cannot say which side is land, so a file
of coastlines without polygons is refused. Needs the optional extra ``pip install "usvnav[chart]"``.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.maps.grid import MapError

POLYGONAL = (3, 6)
"""shapely geometry type ids of Polygon and MultiPolygon."""


def _require() -> tuple[Any, Any]:
    try:
        import pyogrio
        import shapely
    except ImportError:
        raise MapError('a chart file needs the chart extra: pip install "usvnav[chart]" (pyogrio, shapely)') from None
    return pyogrio, shapely


def read_land(path: Path, epsg: int) -> Any:
    """The union of the file's land polygons in the UTM zone ``epsg`` (a shapely geometry); MapError naming the
    file for one that cannot be read, has no polygons or no coordinate reference system."""
    pyogrio, shapely = _require()
    import pyproj

    if not path.is_file():
        raise MapError(f"chart file not found: {path}")
    try:
        meta, _, wkb, _ = pyogrio.raw.read(path, read_geometry=True)
    except Exception as exc:  # GDAL's errors come in many types; each is one line about this file
        raise MapError(f"{path}: not a readable chart ({str(exc).splitlines()[0] if str(exc) else exc})") from None
    geoms = shapely.from_wkb(wkb) if wkb is not None else np.empty(0, object)
    polys = geoms[np.isin(shapely.get_type_id(geoms), POLYGONAL)] if geoms.size else geoms
    if polys.size == 0:
        raise MapError(f"{path}: no polygons (land areas); a coastline of lines cannot say which side is land")
    if not meta.get("crs"):
        raise MapError(f"{path}: no coordinate reference system; give the file one (e.g. ogr2ogr -a_srs EPSG:4326)")
    try:
        to_utm = pyproj.Transformer.from_crs(meta["crs"], epsg, always_xy=True)
    except pyproj.exceptions.CRSError as exc:
        raise MapError(f"{path}: unusable CRS {meta['crs']!r} ({exc})") from None

    def project(xy: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.column_stack(to_utm.transform(xy[:, 0], xy[:, 1]))

    land = shapely.union_all(shapely.make_valid(shapely.transform(polys, project)))
    shapely.prepare(land)
    return land


CHART_SUFFIXES = (".geojson", ".json", ".gpkg", ".shp", ".kml", ".gml", ".fgb", ".sqlite")
"""File suffixes read as charts of land polygons (anything else GDAL reads works through ``build_harbour``)."""


def chart_bbox(path: Path, pad: float = 0.02) -> tuple[float, float, float, float]:
    """``(lat_min, lat_max, lon_min, lon_max)`` of the file's features, widened by ``pad`` of each side's span:
    the extent of a map built from the chart when none is given."""
    pyogrio, _ = _require()
    import pyproj

    if not path.is_file():
        raise MapError(f"chart file not found: {path}")
    try:
        info = pyogrio.read_info(path)
    except Exception as exc:  # GDAL's errors come in many types; each is one line about this file
        raise MapError(f"{path}: not a readable chart ({str(exc).splitlines()[0] if str(exc) else exc})") from None
    if not info.get("crs"):
        raise MapError(f"{path}: no coordinate reference system; give the file one (e.g. ogr2ogr -a_srs EPSG:4326)")
    x0, y0, x1, y1 = (float(v) for v in info["total_bounds"])
    to_geo = pyproj.Transformer.from_crs(info["crs"], 4326, always_xy=True)
    lon0, lat0, lon1, lat1 = to_geo.transform_bounds(x0, y0, x1, y1)
    dlat, dlon = (lat1 - lat0) * pad, (lon1 - lon0) * pad
    return lat0 - dlat, lat1 + dlat, lon0 - dlon, lon1 + dlon


def chart_land(path: Path, epsg: int, transform: list[float], size: int) -> NDArray[np.bool_]:
    """(size, size) land at the pixel centres of the grid ``transform`` (GDAL order, row 0 = north); MapError
    when no land polygon meets the grid (a wrong CRS or box)."""
    _, shapely = _require()
    land = read_land(path, epsg)
    mpp, left, top = transform[0], transform[2], transform[5]
    square = shapely.box(left, top - size * mpp, left + size * mpp, top)
    if not land.intersects(square):
        raise MapError(f"{path}: no land polygon meets the box (is the file's CRS right, and the box?)")
    cols, rows = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
    inside: NDArray[np.bool_] = shapely.contains_xy(land, left + cols * mpp, top - rows * mpp)
    return inside


def chart_source(path: Path, licence: str | None) -> dict[str, str]:
    """The sidecar's ``source`` of a map rasterised from a chart file: its name, SHA-256 and licence."""
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return {
        "dataset": f"user chart {path.name}",
        "sha256": digest,
        "licence": licence or "not stated (the user's file)",
        "provider": "file",
    }
