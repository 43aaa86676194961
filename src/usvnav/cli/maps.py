"""``usvnav maps list|show|build``: the named maps, one map as a file or a figure, and real coastlines rasterised."""

from __future__ import annotations

import argparse
import math
import re
from pathlib import Path
from typing import Any

from usvnav.cli.common import (
    CURRENT_SPECS,
    MAX_SIDE,
    SUMMARIES,
    CliError,
    Parser,
    bounded_int,
    check_outputs,
    finite,
    positive_float,
)


def add_parser(sub: Any) -> None:
    m = sub.add_parser("maps", help=SUMMARIES["maps"])
    msub = m.add_subparsers(dest="maps_command", required=True, parser_class=Parser)
    msub.add_parser("list", help="the named maps")
    ms = msub.add_parser("show", help="render or export one map")
    ms.add_argument("name", help="named map or a .png/.npy file")
    ms.add_argument("--png", type=Path, help="write the map as a north-up black/white PNG")
    ms.add_argument("--npy", type=Path, help="write occ[iy, ix] (row 0 = south, True = obstacle) as .npy")
    ms.add_argument("--figure", type=Path, help="write a figure with the start and the goal area")
    ms.add_argument("--current", metavar="SPEC", help=f"draw this current field (--png F: the figure): {CURRENT_SPECS}")
    ms.add_argument("--wind", metavar="SPEED,DIR", help="with --current: add the leeway drift of this wind")
    ms.add_argument("--time-h", type=finite, default=0.0, metavar="H", help="the field's time (h; default 0)")
    _build_parser(msub.add_parser("build", help="rasterise a real coastline (needs: pip install 'usvnav[harbour]')"))


def _build_parser(mb: argparse.ArgumentParser) -> None:
    mb.add_argument("name", help="map name; a shipped preset (portsmouth, plymouth) is rebuilt from its own bbox")
    mb.add_argument(
        "--bbox",
        type=finite,
        nargs=4,
        metavar=("LAT_MIN", "LAT_MAX", "LON_MIN", "LON_MAX"),
        help="the map's extent in degrees (WGS84); required for a new map",
    )
    mb.add_argument(
        "--size", type=bounded_int(16, MAX_SIDE, "pixels per side"), default=None, help="pixels per side (default 500)"
    )
    mb.add_argument(
        "--source",
        default=None,
        metavar="gshhg|osm|FILE",
        help="coastline data: GSHHG (default), OpenStreetMap (both via roaring-landmask), or a file of land "
        "polygons (GeoJSON, Shapefile, GeoPackage; needs the chart extra)",
    )
    mb.add_argument("--licence", help="the licence of a --source FILE, recorded in the sidecar")
    mb.add_argument(
        "--start",
        type=finite,
        nargs=3,
        metavar=("LAT", "LON", "BEARING"),
        help="mission start (the bearing true, degrees clockwise from true north)",
    )
    mb.add_argument("--goal", type=finite, nargs=2, metavar=("LAT", "LON"), help="mission goal")
    mb.add_argument("--goal-half-m", type=positive_float, default=200.0, help="goal area half-size (m)")
    mb.add_argument("--out", type=Path, default=Path("."), help="folder for NAME.png and NAME.json")


def run(args: argparse.Namespace) -> int:
    if args.maps_command == "list":
        return _list()
    if args.maps_command == "build":
        return _build(args)
    return _show(args)


def _list() -> int:
    from usvnav.maps import NAMED_MAPS
    from usvnav.maps.harbour import HARBOUR_PRESETS

    for name, spec in NAMED_MAPS.items():
        print(f"{name:14s} {spec.size} x {spec.size} px  {spec.description}")
    for name, hp in HARBOUR_PRESETS.items():
        print(f"{name:14s} {hp.size} x {hp.size} px  {hp.description} [{hp.source}, georeferenced]")
    return 0


def _show(args: argparse.Namespace) -> int:
    from usvnav.api import load_map
    from usvnav.evaluation.plots import plot_map
    from usvnav.maps import save_npy, save_png

    source = Path(args.name) if Path(args.name).suffix else None
    check_outputs({"--png": args.png, "--npy": args.npy, "--figure": args.figure}, figures=("--figure",),
                  inputs=(source, source and source.with_suffix(".json")),
                  suffixes=None if args.current or args.wind else {"--png": ".png", "--npy": ".npy"},
                  sidecars=("--png", "--npy"))  # fmt: skip
    grid = load_map(args.name)
    if args.current or args.wind:
        from usvnav.sea.currents import parse_current

        field = parse_current(args.current, grid, args.wind)
        if not (args.png or args.figure):
            raise CliError("--current draws a figure: give --png F")
        out = args.png or args.figure
        title = f"{grid.name}: {field.spec} at {args.time_h:g} h"  # type: ignore[union-attr]
        plot_map(grid, out, title=title, current=field, t=3600.0 * args.time_h)
        print(f"wrote {out} (speed at most {field.max_speed():.2f} m/s)")  # type: ignore[union-attr]
        return 0
    for path, write in ((args.png, save_png), (args.npy, save_npy), (args.figure, plot_map)):
        if path:
            write(grid, path)
            print(f"wrote {path}")
    if not (args.png or args.npy or args.figure):
        print(_describe(grid))
    return 0


def _describe(grid: Any) -> str:
    """What ``maps show NAME`` prints: size, land, scale, the extent in metres and latitude/longitude, and the
    mission (in lat/lon and a true bearing where georeferenced)."""
    lines = [f"{grid.name}: {grid.width} x {grid.height} px, {float(grid.occ.mean()):.1%} obstacle, "
             f"{grid.metres_per_px:g} m/px"]  # fmt: skip
    if grid.has_scale:
        w, h = grid.width * grid.metres_per_px, grid.height * grid.metres_per_px
        lines.append(f"extent {w / 1000:.2f} x {h / 1000:.2f} km")
    box = (grid.georef or {}).get("bbox")
    if box:
        lines.append(f"latitude {box['lat_min']:g} to {box['lat_max']:g}, longitude {box['lon_min']:g} to "
                     f"{box['lon_max']:g} ({grid.georef.get('crs')})")  # fmt: skip
    s = grid.scenario
    if s and grid.georef is not None and "transform" in grid.georef:
        import numpy as np

        from usvnav.maps.harbour import Georef, lat_lon_text

        g = Georef(grid.georef, grid.height)
        lon, lat = g.px_to_lonlat(np.array([s.start[0], s.goal[0]]), np.array([s.start[1], s.goal[1]]))
        bearing = float(g.true_bearing(np.array([s.start[0]]), np.array([s.start[1]]), np.array([s.start[2]]))[0])
        lines.append(f"start {lat_lon_text(lat[0], lon[0])}, bearing {bearing:.1f} deg true; goal "
                     f"{lat_lon_text(lat[1], lon[1])} +/- {s.goal_half * grid.metres_per_px:.0f} m")  # fmt: skip
    elif s:
        lines.append(
            f"start {s.start[:2]} heading {math.degrees(s.start[2]):.0f} deg; goal {s.goal} +/- {s.goal_half:g}"
        )
    return "\n".join(lines)


def _build(args: argparse.Namespace) -> int:
    from usvnav.maps.harbour import HARBOUR_PRESETS, BBox, build_harbour, with_geo_scenario
    from usvnav.maps.io import save_png

    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", args.name) or ".." in args.name:
        raise CliError(f"map name {args.name!r} must be a plain file name (letters, digits, '-', '_', '.')")
    check_outputs({"--out": args.out / f"{args.name}.png"})  # before the coastline is read and rasterised
    preset = HARBOUR_PRESETS.get(args.name)
    if args.bbox is None and preset is None:
        raise CliError(f"--bbox LAT_MIN LAT_MAX LON_MIN LON_MAX is required for a new map {args.name!r}")
    own = preset is not None and args.bbox is None  # a shipped preset rebuilt with its own mission
    bbox = BBox(*args.bbox) if args.bbox is not None else preset.bbox  # type: ignore[union-attr]
    size = args.size or (preset.size if preset else 500)
    source = args.source or (preset.source if preset else "gshhg")
    for lat in (bbox.lat_min, bbox.lat_max, *(v[0] for v in (args.start, args.goal) if v)):
        if not -90 <= lat <= 90:
            raise CliError(f"latitude {lat:g} is outside -90..90")
    grid = build_harbour(args.name, bbox, size, source, args.licence)
    start = tuple(args.start) if args.start else (preset.start if own else None)  # type: ignore[union-attr]
    goal = tuple(args.goal) if args.goal else (preset.goal if own else None)  # type: ignore[union-attr]
    if (start is None) != (goal is None):
        raise CliError("give both --start and --goal, or neither")
    if start is not None and goal is not None:
        half = preset.goal_half_m if own and not args.start else args.goal_half_m  # type: ignore[union-attr]
        grid = with_geo_scenario(grid, start, goal, half)  # type: ignore[arg-type]
    out = args.out / f"{args.name}.png"
    save_png(grid, out)
    crs = (grid.georef or {}).get("crs")
    print(
        f"wrote {out} and {out.with_suffix('.json')} ({grid.metres_per_px:.2f} m/px, {crs}, {grid.occ.mean():.0%} land)"
    )
    return 0
