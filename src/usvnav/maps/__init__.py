"""Maps: occupancy grids, map files, generated paper maps and exact raster geometry. Knows nothing of RL."""

from __future__ import annotations

from pathlib import Path

from usvnav.maps.generate import DEFAULT_MAP, NAMED_MAPS, check_scenario, named_map, random_map
from usvnav.maps.geometry import CollisionRaster, in_box, segment_hits_box
from usvnav.maps.grid import LatLon, MapError, OccupancyGrid, Scenario
from usvnav.maps.harbour import HARBOUR_PRESETS
from usvnav.maps.io import load_map_file, load_npy, load_png, save_npy, save_png

HARBOUR_NAMES = tuple(HARBOUR_PRESETS)
"""Shipped georeferenced harbour maps (PNG + sidecar in ``usvnav/maps/presets``; no extra needed to load)."""
_HARBOUR_CACHE: dict[str, OccupancyGrid] = {}


def harbour_map(name: str) -> OccupancyGrid:
    """A shipped harbour preset (cached)."""
    from importlib.resources import files

    if name not in _HARBOUR_CACHE:
        path = files("usvnav.maps") / "presets" / f"{name}.png"
        _HARBOUR_CACHE[name] = load_png(Path(str(path)), name)
    return _HARBOUR_CACHE[name]


def load_map(
    name_or_path: str | Path,
    bbox: tuple[float, float, float, float] | None = None,
    size: int | None = None,
    licence: str | None = None,
) -> OccupancyGrid:
    """A named map (``usvnav maps list``), a harbour preset, a ``.png`` / ``.npy`` file (with its sidecar
    ``NAME.json``, if any), or a chart of land polygons (GeoJSON, GeoPackage, Shapefile, ...; the chart extra)
    rasterised on a ``size`` x ``size`` UTM grid (default 500) over ``bbox`` = ``(lat_min, lat_max, lon_min,
    lon_max)`` (default: the chart's extent); ``licence`` is recorded with it."""
    from usvnav.maps.chart import CHART_SUFFIXES

    text = str(name_or_path)
    chart = text.lower().endswith(CHART_SUFFIXES)
    if not chart and (bbox is not None or size is not None or licence is not None):
        raise MapError(f"map {text!r}: bbox, size and licence apply to a chart file of land polygons only")
    if text in NAMED_MAPS:
        return named_map(text)
    if text in HARBOUR_NAMES:
        return harbour_map(text)
    if chart:
        from usvnav.maps.chart import chart_bbox
        from usvnav.maps.harbour import BBox, build_harbour

        path = Path(text)
        box = BBox(*(bbox if bbox is not None else chart_bbox(path)))
        return build_harbour(path.stem, box, 500 if size is None else size, str(path), licence)
    if text.lower().endswith((".png", ".npy")) or Path(text).exists():
        return load_map_file(text)
    found = find_built_map(text)
    if found is not None:
        return load_map_file(found)
    known = ", ".join([*NAMED_MAPS, *HARBOUR_NAMES])
    raise MapError(
        f"unknown map {text!r}: not a named map ({known}), a .png/.npy file, a chart of land polygons, nor a map "
        f"built as {text}.png in the current folder or a folder of ${MAP_PATH_VARIABLE}"
    )


MAP_PATH_VARIABLE = "USVNAV_MAP_PATH"
"""Folders (separated by the system's path separator) searched for a map given by name (``NAME.png`` or
``NAME.npy`` with its sidecar, as ``usvnav maps build NAME --out FOLDER`` writes it), after the current folder."""


def find_built_map(name: str) -> Path | None:
    """The file of a map built by name (``NAME.png``, else ``NAME.npy``) in the current folder or a folder of
    :data:`MAP_PATH_VARIABLE`, or None; a name with a folder or a suffix is not looked up."""
    import os

    if not name or Path(name).name != name or Path(name).suffix:
        return None
    folders = [Path("."), *(Path(p) for p in os.environ.get(MAP_PATH_VARIABLE, "").split(os.pathsep) if p)]
    for folder in folders:
        for suffix in (".png", ".npy"):
            if (folder / f"{name}{suffix}").is_file():
                return folder / f"{name}{suffix}"
    return None


__all__ = [
    "DEFAULT_MAP",
    "HARBOUR_NAMES",
    "LatLon",
    "NAMED_MAPS",
    "CollisionRaster",
    "MapError",
    "OccupancyGrid",
    "Scenario",
    "check_scenario",
    "in_box",
    "load_map",
    "load_map_file",
    "load_npy",
    "load_png",
    "named_map",
    "random_map",
    "save_npy",
    "save_png",
    "segment_hits_box",
]
