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
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.maps.grid import MapError

POLYGONAL = (3, 6)
"""shapely geometry type ids of Polygon and MultiPolygon."""
COLLECTION = 7
"""shapely's type id of a GeometryCollection."""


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
        with warnings.catch_warnings():  # GDAL's notes on a broken geometry: the checks below name the feature
            warnings.simplefilter("ignore", RuntimeWarning)
            meta, _, wkb, _ = pyogrio.raw.read(path, read_geometry=True)
    except Exception as exc:  # GDAL's errors come in many types; each is one line about this file
        raise MapError(f"{path}: not a readable chart ({str(exc).splitlines()[0] if str(exc) else exc})") from None
    polys = _polygons(path, wkb if wkb is not None else [], shapely)
    if polys.size == 0:
        raise MapError(f"{path}: no polygons (land areas); a coastline of lines cannot say which side is land")
    check_declared_crs(path)
    if not meta.get("crs"):
        raise MapError(f"{path}: no coordinate reference system; give the file one (e.g. ogr2ogr -a_srs EPSG:4326)")
    try:
        to_utm = pyproj.Transformer.from_crs(meta["crs"], epsg, always_xy=True)
    except pyproj.exceptions.CRSError as exc:
        raise MapError(f"{path}: unusable CRS {meta['crs']!r} ({exc})") from None

    def project(xy: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.column_stack(to_utm.transform(xy[:, 0], xy[:, 1]))

    try:
        land = shapely.union_all(shapely.make_valid(shapely.transform(polys, project)))
    except shapely.errors.GEOSException as exc:  # pragma: no cover - every known cause is refused above
        raise MapError(f"{path}: the land polygons cannot be combined ({exc})") from None
    shapely.prepare(land)
    return land


def _polygons(path: Path, wkb: Any, shapely: Any) -> NDArray[np.object_]:
    """The file's polygons, each decoded and checked on its own so that a broken one is named by its feature
    number: a ring of fewer than 4 points, or a coordinate that is not a finite number, is refused."""
    out = []
    for i, blob in enumerate(wkb):
        if blob is None:
            continue
        try:
            with np.errstate(invalid="ignore"):  # a NaN coordinate: refused below, by its feature number
                geom = shapely.from_wkb(blob)
        except shapely.errors.GEOSException as exc:
            raise MapError(f"{path}: feature {i + 1} is not a valid geometry ({str(exc).strip()})") from None
        if shapely.get_type_id(geom) == COLLECTION:  # the polygons of a collection are land too
            parts = shapely.get_parts(geom)
            geom = shapely.multipolygons(parts[np.isin(shapely.get_type_id(parts), POLYGONAL)])
        if shapely.get_type_id(geom) not in POLYGONAL or shapely.is_empty(geom):
            continue
        if not np.isfinite(shapely.get_coordinates(geom)).all():
            raise MapError(f"{path}: feature {i + 1} has a coordinate that is not a finite number (NaN or infinity)")
        rings = shapely.get_rings(geom)
        short = [r for r in rings if shapely.get_num_coordinates(r) < 4]
        if short:
            raise MapError(f"{path}: feature {i + 1} has a ring of {shapely.get_num_coordinates(short[0])} points "
                           "(a polygon's ring needs at least 4, the last equal to the first)")  # fmt: skip
        out.append(geom)
    return np.asarray(out, dtype=object)


def check_declared_crs(path: Path) -> None:
    """A GeoJSON file's own ``crs`` member (the 2008 form: ``{"type": "name", "properties": {"name": ...}}``),
    refused when pyproj does not know it: GDAL would silently read the file as WGS84 instead."""
    import json

    import pyproj

    try:
        with path.open("rb") as f:
            if f.read(4096).lstrip()[:1] != b"{":  # not GeoJSON, whatever the file's name
                return
        doc = json.loads(path.read_text(encoding="utf-8"), parse_constant=lambda c: None)
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return  # GDAL read it; what it could not say about the CRS it has said already
    crs = doc.get("crs") if isinstance(doc, dict) else None
    if crs is None:
        return
    name = (
        crs.get("properties", {}).get("name")
        if isinstance(crs, dict) and isinstance(crs.get("properties"), dict)
        else None
    )
    if not isinstance(name, str):
        raise MapError(f"{path}: its 'crs' member names no CRS (expected {{\"type\": \"name\", \"properties\": "
                       "{\"name\": \"EPSG:4326\"}})")  # fmt: skip
    try:
        pyproj.CRS.from_user_input(name)
    except pyproj.exceptions.CRSError:
        raise MapError(
            f"{path}: unknown CRS {name!r} in its 'crs' member (refused rather than read as WGS84)"
        ) from None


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
    check_declared_crs(path)
    if not info.get("crs"):
        raise MapError(f"{path}: no coordinate reference system; give the file one (e.g. ogr2ogr -a_srs EPSG:4326)")
    x0, y0, x1, y1 = (float(v) for v in info["total_bounds"])
    if not all(np.isfinite((x0, y0, x1, y1))):
        raise MapError(f"{path}: the features' extent is not finite (a coordinate is NaN or infinite)")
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
