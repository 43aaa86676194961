"""``usvnav plan METHOD``: one mission, by a trained generalist or a classical planner (:func:`usvnav.api.plan`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from usvnav.cli.common import (
    SUMMARIES,
    CliError,
    add_sea_flags,
    bounded_int,
    check_outputs,
    finite,
    non_negative_float,
    positive_float,
    step_px,
)
from usvnav.planners import DEFAULT_CLEARANCE_M, DEFAULT_CLEARANCE_PX
from usvnav.planners.memory import DEFAULT_PLAN_BUDGET_GB


def add_parser(sub: Any) -> None:
    from usvnav.planners import LOOKAHEAD, METHODS

    pn = sub.add_parser("plan", help=SUMMARIES["plan"])
    pn.add_argument(
        "method",
        choices=METHODS,
        help="rl (the shipped generalist), fmm, astar, apf, or time-optimal (the fastest route in a current)",
    )
    pn.add_argument(
        "--policy", type=Path, metavar="RUN", help="generalist run directory (rl; default: the shipped one)"
    )
    pn.add_argument(
        "--start", type=finite, nargs=3, metavar=("X", "Y", "HEADING_DEG"), help="start (px, deg CCW from +x)"
    )
    pn.add_argument("--goal", type=finite, nargs=2, metavar=("X", "Y"), help="goal centre (px)")
    pn.add_argument("--goal-half", type=positive_float, metavar="PX", help="goal area half-size (default 10)")
    pn.add_argument(
        "--start-geo",
        type=finite,
        nargs=3,
        metavar=("LAT", "LON", "BEARING_DEG"),
        help="start on a georeferenced map (WGS84; true bearing, clockwise from true north)",
    )
    pn.add_argument("--goal-geo", type=finite, nargs=2, metavar=("LAT", "LON"), help="goal on a georeferenced map")
    pn.add_argument("--goal-half-m", type=positive_float, metavar="M", help="goal area half-size in metres")
    psrc = pn.add_mutually_exclusive_group()
    psrc.add_argument(
        "--scenario", help="a paper experiment (sets map and speed; `usvnav train single --help` lists them)"
    )
    psrc.add_argument("--map", help="named map or a .png/.npy file (default: complex)")
    add_unit_flags(pn)
    pn.add_argument(
        "--lookahead",
        type=bounded_int(0, 1000, "a whole number of steps"),
        metavar="STEPS",
        help=f"rl: simulate each move this many steps ahead before deciding (default {LOOKAHEAD}; 0: the policy alone)",
    )
    pn.add_argument("--memory-budget", type=positive_float, metavar="GB", default=DEFAULT_PLAN_BUDGET_GB,
                    help="refuse, before allocating, a plan estimated to need more memory (default "
                    f"{DEFAULT_PLAN_BUDGET_GB:g} GB)")  # fmt: skip
    pn.add_argument("--json", type=Path, help="write the path JSON (the shape of usvnav eval)")
    pn.add_argument("--plot", type=Path, help="write the path figure")
    add_export_flags(pn)
    add_traffic_flags(pn)
    add_sea_flags(pn, "time-optimal", vessel_default=None, shown="otter")
    pn.add_argument("--depart-h", type=finite, metavar="H", help="time-optimal: departure time (h; default 0)")


def add_unit_flags(pn: Any) -> None:
    """The step, speed and safety-margin flags: SI on a map with a scale, px on one without."""
    pn.add_argument(
        "--speed", type=step_px, help="maps without a scale: step length (px), the policy's for rl, the "
        "turn-feasibility count's for fmm, astar and apf (on a map with a scale: --leg-m or --step-s)",
    )  # fmt: skip
    pn.add_argument("--leg-m", type=positive_float, metavar="M", help="maps with a scale: step length in metres")
    pn.add_argument(
        "--step-s", type=positive_float, metavar="S", help="maps with a scale: decision interval in s (the step is "
        "the speed times it)",
    )  # fmt: skip
    speed = pn.add_mutually_exclusive_group()
    speed.add_argument("--speed-kn", type=positive_float, metavar="KN", help="speed over ground in knots (times "
                       "the route; default the Otter's 3 m/s)")  # fmt: skip
    speed.add_argument("--speed-mps", type=positive_float, metavar="MPS", help="speed over ground in m/s")
    margin = pn.add_mutually_exclusive_group()
    margin.add_argument(
        "--clearance-m", type=non_negative_float, metavar="M", help=f"safety margin every planner keeps from land "
        f"along the whole route, metres (default {DEFAULT_CLEARANCE_M:g} m on a map with a scale; 0: none)",
    )  # fmt: skip
    margin.add_argument(
        "--clearance-px", type=non_negative_float, metavar="PX", help="maps without a scale: the margin in px "
        f"(default {DEFAULT_CLEARANCE_PX:g})",
    )  # fmt: skip


def add_traffic_flags(pn: Any) -> None:
    """``--traffic`` and ``--domain-m``: other vessels on the water (rl, a map with a scale)."""
    from usvnav.traffic import DEFAULT_DOMAIN_M

    pn.add_argument("--traffic", type=Path, metavar="FILE", help="rl: other vessels, a CSV (id,t_s,x,y,cog_deg,"
                    "sog_mps in px, or id,t_s,lat,lon,cog_deg,sog_kn) or AIS NMEA (!AIVDM with a time per line); "
                    "the plan is timed and judged target by target (CPA, COLREG rule, ship domain)")  # fmt: skip
    pn.add_argument("--domain-m", type=positive_float, metavar="M", help="with --traffic: the ship domain, a circle "
                    f"round the own vessel (default {DEFAULT_DOMAIN_M:g} m)")  # fmt: skip


def add_export_flags(pn: Any) -> None:
    """``--export-*``: the route written for a vehicle or a chart plotter straight from ``plan``."""
    pn.add_argument("--export-gpx", type=Path, metavar="FILE", help="write the route as GPX 1.1 (chart plotters)")
    pn.add_argument("--export-geojson", type=Path, metavar="FILE", help="write the route as GeoJSON, with times")
    pn.add_argument("--export-qgc", type=Path, metavar="FILE", help="write a QGroundControl WPL mission")
    pn.add_argument("--export-csv", type=Path, metavar="FILE", help="write the trajectory as CSV: t, lat, lon, "
                    "true heading, speed every second (a map without a scale: the route's points in px)")  # fmt: skip


def mission_points(args: argparse.Namespace, load_grid: Any) -> tuple[Any, Any, float | None]:
    """(start, goal, goal_half) of the options: px tuples, :class:`usvnav.maps.LatLon`, or the map's own (None);
    the goal half-size in px, or in metres for a LatLon goal (``load_grid()``: the map, loaded only to convert
    a half-size given in the other unit)."""
    from usvnav.maps.grid import LatLon

    if args.goal_half is not None and args.goal_half_m is not None:
        raise CliError("give the goal area's half-size in px (--goal-half) or in metres (--goal-half-m), not both")
    geo = args.start_geo is not None or args.goal_geo is not None
    if geo:
        if args.start_geo is None or args.goal_geo is None:
            raise CliError("give both --start-geo LAT LON BEARING_DEG and --goal-geo LAT LON")
        if args.start is not None or args.goal is not None:
            raise CliError("give the mission in px (--start/--goal) or in lat/lon (--start-geo/--goal-geo), not both")
        half_m = args.goal_half_m if args.goal_half is None else args.goal_half * load_grid().metres_per_px
        return LatLon(*args.start_geo), LatLon(*args.goal_geo), half_m
    if (args.start is None) != (args.goal is None):
        raise CliError("give both --start X Y HEADING_DEG and --goal X Y, or neither")
    if args.goal_half_m is not None:
        grid = load_grid()
        if not grid.has_scale:
            raise CliError(f"--goal-half-m needs a map with a scale in metres; {grid.name!r} has none (--goal-half PX)")
        return args.start, args.goal, args.goal_half_m / grid.metres_per_px
    return args.start, args.goal, args.goal_half


def run(args: argparse.Namespace) -> int:
    import usvnav.api as api
    from usvnav.maps import DEFAULT_MAP
    from usvnav.planners import METHOD_OPTIONS

    if args.scenario is not None:
        from usvnav.experiments.scenarios import SCENARIOS

        if args.scenario not in SCENARIOS:
            raise CliError(f"unknown scenario {args.scenario!r}; known: {', '.join(SCENARIOS)}")
    name = args.map or (_scenario_map(args.scenario) if args.scenario else DEFAULT_MAP)
    start, goal, goal_half = mission_points(args, lambda: api.load_map(name))
    options = {
        "policy": args.policy, "lookahead": args.lookahead, "current": args.current, "wind": args.wind,
        "vessel": args.vessel, "depart_h": args.depart_h, "speed": args.speed, "leg_m": args.leg_m,
        "step_s": args.step_s, "speed_kn": args.speed_kn, "speed_mps": args.speed_mps, "traffic": args.traffic,
        "domain_m": args.domain_m,
    }  # fmt: skip
    given = {k: v for k, v in options.items() if v is not None}
    unused = [f"--{k.replace('_', '-')}" for k in given if k not in METHOD_OPTIONS[args.method]]
    if unused:
        why = " (the vessel sails at its own speed)" if args.method == "time-optimal" else ""
        raise CliError(f"{', '.join(unused)}: not an option of {args.method} planning{why}")
    exports = {f"--export-{k}": getattr(args, f"export_{k}") for k in EXPORTS}
    map_file = Path(name) if Path(name).suffix else None
    check_outputs({"--json": args.json, "--plot": args.plot, **exports}, figures=("--plot",),
                  inputs=(map_file, map_file and map_file.with_suffix(".json"), args.traffic))  # fmt: skip
    geo = [flag for flag in ("--export-gpx", "--export-qgc", "--export-geojson") if exports[flag] is not None]
    if geo and not _georeferenced(api.load_map(name)):
        raise CliError(f"{', '.join(geo)}: map {name!r} is not georeferenced (latitude and longitude are needed); "
                       "--export-csv and --json work on any map")  # fmt: skip
    try:
        route = api.plan(args.scenario or args.map or DEFAULT_MAP, start, goal, args.method, goal_half=goal_half,
                         clearance_m=args.clearance_m, clearance_px=args.clearance_px,
                         memory_budget_gb=args.memory_budget, **given)  # fmt: skip
    except ValueError as error:  # the units' and options' checks of the API: one line, exit 2
        from usvnav.maps.grid import MapError

        if isinstance(error, MapError):
            raise
        raise CliError(_flag_names(str(error))) from None
    if args.json:
        route.to_json(args.json)
    if args.plot:
        title = f"{route.result['map']}: {'generalist' if args.method == 'rl' else args.method}"
        route.plot(args.plot, title=title)
    print(route.summary())
    if route.success:
        for path in export_route(route, args):
            print(f"wrote {path}")
    elif any(getattr(args, f"export_{k}") for k in EXPORTS):
        print("no export: the route does not arrive")
    return 0 if route.success else 1


EXPORTS = ("gpx", "geojson", "qgc", "csv")


def export_route(route: Any, args: argparse.Namespace) -> list[Path]:
    """The files of ``--export-*`` written from ``route``."""
    written: list[Path] = []
    if len(route.path_px) < 2:  # the start is inside the goal area: no leg to sail
        if any(getattr(args, f"export_{k}") for k in EXPORTS):
            print("no export: the start is inside the goal area (no move to hand to a vehicle)")
        return written
    csv = route.to_trajectory_csv if route.grid.has_scale else route.to_csv  # timed samples need metres
    writers = {"gpx": route.to_gpx, "geojson": route.to_geojson, "qgc": route.to_qgc_wpl, "csv": csv}
    for kind in EXPORTS:
        path = getattr(args, f"export_{kind}")
        if path is not None:
            writers[kind](path)
            written.append(path)
    return written


def _georeferenced(grid: Any) -> bool:
    return grid.georef is not None and "transform" in grid.georef


def _flag_names(message: str) -> str:
    """An API message with its option names as the command line spells them."""
    import re

    names = ("speed_mps", "speed_kn", "leg_m", "step_s", "clearance_m", "clearance_px", "domain_m", "traffic",
             "speed")  # fmt: skip
    message = message.replace("memory_budget_gb: ", "")
    message = re.sub(r"^vessel\b", "--vessel", message)  # the option, where a message starts with it
    return re.sub(r"\b(" + "|".join(names) + r")\b", lambda m: "--" + m.group(1).replace("_", "-"), message)


def _scenario_map(name: str) -> str:
    from usvnav.experiments.scenarios import SCENARIOS

    return SCENARIOS[name].map
