"""Reading and writing maps: PNG (black = obstacle, row 0 = north) and ``.npy`` (``occ[iy, ix]``, row 0 = south).

The north-up / south-up flip happens here and nowhere else (docs/guide/maps.md). A map file ``NAME.png``
or ``NAME.npy`` may carry a sidecar ``NAME.json``: the georeference (``crs``, ``transform``, ``metres_per_px``,
``bbox``, ``source``) and/or the mission (``scenario``: ``start`` x, y, heading in rad; ``goal``; ``goal_half``).
Every problem a user's file can have raises :class:`MapError` with one line naming the file and the problem.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.io import atomic_write_files, json_bytes
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario
from usvnav.validate import MAX_STEP_PX

MAX_SIDE = MAX_STEP_PX
"""Largest accepted map side in px (20000: a 20000 x 20000 grid is 400 MB of bool; anything bigger is a
mistake)."""


def _check_grid_array(arr: NDArray[Any], where: str) -> NDArray[np.bool_]:
    if arr.ndim != 2:
        raise MapError(f"{where}: expected a 2-D grid, got shape {arr.shape}")
    if min(arr.shape) < 2 or max(arr.shape) > MAX_SIDE:
        raise MapError(f"{where}: grid shape {arr.shape} is outside 2..{MAX_SIDE} px per side")
    if arr.dtype == np.bool_:
        out = arr
    elif np.issubdtype(arr.dtype, np.number):
        if not np.isin(arr, (0, 1)).all():
            raise MapError(f"{where}: grid values must be 0/1 or bool, found others")
        out = arr.astype(bool)
    else:
        raise MapError(f"{where}: grid dtype {arr.dtype} is not bool or numeric")
    if out.all():
        raise MapError(f"{where}: every cell is an obstacle (all land)")
    return np.ascontiguousarray(out)


def grid_from_array(arr: Any, name: str = "array") -> OccupancyGrid:
    """A map from an array ``occ[iy, ix]`` (row 0 = south; True/1 = obstacle), checked as a map file is."""
    return OccupancyGrid(_check_grid_array(np.asarray(arr), f"map {name!r}"), name)


def load_npy(path: str | Path, name: str | None = None) -> OccupancyGrid:
    """Load ``occ[iy, ix]`` (row 0 = south, True/1 = obstacle) from a ``.npy`` file. Pickles are refused."""
    path = Path(path)
    if not path.is_file():
        raise MapError(f"map file not found: {path}")
    try:  # the header first (a memory map allocates nothing): a shape beyond any map is refused unread
        head = np.load(path, mmap_mode="r", allow_pickle=False)
        if isinstance(head, np.ndarray) and (head.ndim != 2 or max(head.shape, default=0) > MAX_SIDE):
            raise MapError(f"{path}: grid shape {head.shape} is not a 2-D grid of 2..{MAX_SIDE} px per side")
        del head
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise MapError(f"{path}: not a readable .npy grid ({str(exc).splitlines()[0] if str(exc) else exc})") from None
    if not isinstance(arr, np.ndarray):
        raise MapError(f"{path}: not a single .npy array")
    return _with_sidecar(_check_grid_array(arr, str(path)), path, name)


def _with_sidecar(occ: NDArray[np.bool_], path: Path, name: str | None) -> OccupancyGrid:
    """The grid of a map file with what its sidecar ``NAME.json`` (if one lies beside it) adds: the mission
    (``scenario``), the scale and the georeference."""
    sidecar = path.with_suffix(".json")
    meta = read_sidecar(sidecar) if sidecar.is_file() else {}
    scenario = meta.pop("scenario", None)
    mpp = float(meta.get("metres_per_px", 1.0))
    georef = meta if {"crs", "transform"} & meta.keys() else None
    return OccupancyGrid(occ, name or path.stem, scenario, mpp, georef)


def save_npy(grid: OccupancyGrid, path: str | Path, sidecar: bool = True) -> None:
    """Write ``occ[iy, ix]`` (row 0 = south) as a bool ``.npy`` and its sidecar (see :func:`sidecar_json`) as one
    atomic unit: both files or neither."""
    import io

    buf = io.BytesIO()
    np.save(buf, grid.occ, allow_pickle=False)
    _write_map(Path(path), buf.getvalue(), grid if sidecar else None)


def _write_map(path: Path, data: bytes, grid: OccupancyGrid | None) -> None:
    """The map file ``path`` and, for ``grid`` with a georeference or a mission, its sidecar ``NAME.json``, written
    as one unit (:func:`usvnav.io.atomic_write_files`): a full disk never leaves one without the other."""
    files: dict[Path, bytes] = {path: data}
    meta = sidecar_json(grid) if grid is not None else None
    if meta is not None:
        files[path.with_suffix(".json")] = json_bytes(meta)
    atomic_write_files(files)


def sidecar_json(grid: OccupancyGrid) -> dict[str, Any] | None:
    """The sidecar of a map file: what makes the file load back as the same map with the same mission (its
    georeference or scale, and its scenario); None for a bare grid (no sidecar is written)."""
    if grid.georef is None and grid.scenario is None:
        return None
    meta = dict(grid.georef or {})
    if grid.georef is None and grid.metres_per_px != 1.0:
        meta["metres_per_px"] = grid.metres_per_px
    if grid.scenario is not None:
        meta["scenario"] = scenario_to_json(grid.scenario)
    return meta


def _image_to_occ(img: Any, where: str) -> NDArray[np.bool_]:

    if img.mode in ("RGBA", "LA", "PA") or (img.mode == "P" and "transparency" in img.info):
        img = img.convert("RGBA")
        arr = np.asarray(img)
        if (arr[..., 3] != 255).any():
            raise MapError(f"{where}: image has transparent pixels; use an opaque black/white image")
        img = img.convert("RGB")
    gray = np.asarray(img.convert("L") if img.mode != "1" else img.convert("L"))
    if gray.ndim != 2:
        raise MapError(f"{where}: cannot read a 2-D image")
    values = np.unique(gray)
    if not np.isin(values, (0, 255)).all():
        raise MapError(
            f"{where}: image is not binary (found {values.size} grey levels; expected only black 0 and white 255)"
        )
    # Image row 0 is north; the grid's row 0 is south.
    result: NDArray[np.bool_] = (gray == 0)[::-1]
    return result


def load_png(path: str | Path, name: str | None = None) -> OccupancyGrid:
    """Load a black (obstacle) / white (water) PNG, and its sidecar JSON if one lies beside it."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise MapError(f"map file not found: {path}")
    bomb_limit = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = MAX_SIDE * MAX_SIDE  # our own limit (checked below) replaces PIL's warning threshold
    try:
        with Image.open(path) as img:
            img.load()
            if max(img.size) > MAX_SIDE:
                raise MapError(f"{path}: image {img.size[0]} x {img.size[1]} exceeds {MAX_SIDE} px per side")
            occ = _image_to_occ(img, str(path))
    except MapError:
        raise
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise MapError(f"{path}: not a readable image ({exc})") from None
    except Image.DecompressionBombError as exc:  # pragma: no cover - depends on PIL limits
        raise MapError(f"{path}: image too large ({exc})") from None
    finally:
        Image.MAX_IMAGE_PIXELS = bomb_limit
    return _with_sidecar(_check_grid_array(occ, str(path)), path, name)


def save_png(grid: OccupancyGrid, path: str | Path, sidecar: bool = True) -> None:
    """Write the grid as a north-up black/white PNG and its sidecar (see :func:`sidecar_json`) as one atomic
    unit."""
    import io

    from PIL import Image

    img = Image.fromarray(np.where(grid.occ[::-1], 0, 255).astype(np.uint8), mode="L")
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    _write_map(Path(path), buf.getvalue(), grid if sidecar else None)


def scenario_to_json(s: Scenario) -> dict[str, Any]:
    return {"start": list(s.start), "goal": list(s.goal), "goal_half": s.goal_half}


def _finite_list(value: Any, n: int, key: str, where: str) -> list[float]:
    if not isinstance(value, list | tuple) or len(value) != n:
        raise MapError(f"{where}: {key!r} must be a list of {n} numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise MapError(f"{where}: {key!r} must be a list of {n} finite numbers, got {value!r}")
        out.append(float(v))
    return out


SIDECAR_KEYS = frozenset({"crs", "transform", "metres_per_px", "bbox", "size", "source", "scenario", "scenario_geo"})
"""What a sidecar holds (docs/guide/maps.md); any other key is a mistake (a typo, or another file's JSON)."""


def _check_bbox(box: Any, where: str) -> None:
    keys = ("lat_min", "lat_max", "lon_min", "lon_max")
    if not isinstance(box, dict) or set(box) != set(keys):
        raise MapError(f"{where}: 'bbox' must be an object of {', '.join(keys)}, got {box!r}")
    lat0, lat1, lon0, lon1 = _finite_list([box[k] for k in keys], 4, "bbox", where)
    if not (-90 <= lat0 < lat1 <= 90 and -180 <= lon0 < lon1 <= 360):
        raise MapError(f"{where}: 'bbox' must have -90 <= lat_min < lat_max <= 90 and lon_min < lon_max, got {box}")


def _check_transform(t: list[float], meta: dict[str, Any], where: str) -> None:
    """A pixel-to-CRS transform (GDAL order) that is invertible and, in a CRS of metres, agrees with
    ``metres_per_px`` (the scale every length in metres is read with)."""
    import pyproj

    a, b, _, d, e, _ = t
    det = a * e - b * d
    if not (math.isfinite(det) and abs(det) > 0):
        raise MapError(f"{where}: 'transform' {t} is not invertible (its pixel has no area)")
    crs = pyproj.CRS.from_user_input(meta["crs"])
    unit = crs.axis_info[0].unit_name if crs.axis_info else ""
    if crs.is_projected and unit in ("metre", "meter"):
        size = math.sqrt(abs(det))
        mpp = meta.get("metres_per_px")
        if mpp is None:
            raise MapError(f"{where}: 'metres_per_px' is missing; the transform says {size:g} m a px")
        if abs(float(mpp) - size) > 0.01 * size:
            raise MapError(f"{where}: 'metres_per_px' {mpp:g} disagrees with the transform's {size:g} m a px")


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not a JSON number")


def _checked_crs(crs: Any, where: str) -> str:
    """The sidecar's ``crs`` when pyproj knows it; MapError otherwise (an unknown CRS is refused, never replaced)."""
    import pyproj

    if not isinstance(crs, str | int) or isinstance(crs, bool):
        raise MapError(f"{where}: 'crs' must be a string such as \"EPSG:32630\", got {crs!r}")
    try:
        pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError:
        raise MapError(f'{where}: unknown CRS {crs!r} (give an EPSG code such as "EPSG:32630", or WKT)') from None
    return str(crs) if isinstance(crs, str) else f"EPSG:{crs}"


def read_sidecar(path: str | Path) -> dict[str, Any]:
    """Read and validate a map sidecar JSON. Returns a dict; ``scenario`` (if any) is a :class:`Scenario`."""
    path = Path(path)
    try:
        meta = json.loads(path.read_text(encoding="utf-8"), parse_constant=_no_constant)
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError is a ValueError
        raise MapError(f"{path}: not a readable JSON sidecar ({exc})") from None
    except RecursionError:
        raise MapError(f"{path}: not a readable JSON sidecar (nested too deeply)") from None
    if not isinstance(meta, dict):
        raise MapError(f"{path}: sidecar must be a JSON object")
    where = str(path)
    unknown = sorted(set(meta) - SIDECAR_KEYS)
    if unknown:
        raise MapError(
            f"{where}: unknown sidecar key {unknown[0]!r} (a sidecar holds {', '.join(sorted(SIDECAR_KEYS))})"
        )
    if "crs" in meta:
        meta["crs"] = _checked_crs(meta["crs"], where)
    if "transform" in meta and "crs" not in meta:
        raise MapError(f"{where}: a 'transform' needs its 'crs' (e.g. \"EPSG:32630\")")
    if "bbox" in meta:
        _check_bbox(meta["bbox"], where)
    if "metres_per_px" in meta:
        mpp = meta["metres_per_px"]
        if isinstance(mpp, bool) or not isinstance(mpp, int | float) or not (np.isfinite(mpp) and mpp > 0):
            raise MapError(f"{where}: 'metres_per_px' must be a positive number, got {mpp!r}")
    if "transform" in meta:
        _check_transform(_finite_list(meta["transform"], 6, "transform", where), meta, where)
    if "scenario" in meta:
        sc = meta["scenario"]
        if not isinstance(sc, dict):
            raise MapError(f"{where}: 'scenario' must be an object")
        start = _finite_list(sc.get("start"), 3, "scenario.start", where)
        goal = _finite_list(sc.get("goal"), 2, "scenario.goal", where)
        half = sc.get("goal_half", 20.0)
        if isinstance(half, bool) or not isinstance(half, int | float) or not (np.isfinite(half) and half > 0):
            raise MapError(f"{where}: 'scenario.goal_half' must be a positive number, got {half!r}")
        meta["scenario"] = Scenario((start[0], start[1], start[2]), (goal[0], goal[1]), float(half))
    return meta


def load_map_file(path: str | Path) -> OccupancyGrid:
    """Load a ``.png`` or ``.npy`` map by its extension."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        return load_npy(path)
    if suffix == ".png":
        return load_png(path)
    raise MapError(f"{path}: unsupported map file type {suffix!r} (use .png or .npy)")
