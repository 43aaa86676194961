"""Maps: occupancy grids, map files, generated paper maps and exact raster geometry. Knows nothing of RL."""

from __future__ import annotations

from pathlib import Path

from usvnav.maps.generate import DEFAULT_MAP, NAMED_MAPS, check_scenario, named_map, random_map
from usvnav.maps.geometry import CollisionRaster, in_box, segment_hits_box
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario
from usvnav.maps.io import load_map_file, load_npy, load_png, save_npy, save_png


def load_map(name_or_path: str | Path) -> OccupancyGrid:
    """A named map (``usvnav maps list``) or a ``.png`` / ``.npy`` file."""
    text = str(name_or_path)
    if text in NAMED_MAPS:
        return named_map(text)
    if text.lower().endswith((".png", ".npy")) or Path(text).exists():
        return load_map_file(text)
    raise MapError(f"unknown map {text!r}: not a named map ({', '.join(NAMED_MAPS)}) nor a .png/.npy file")


__all__ = [
    "DEFAULT_MAP",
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
