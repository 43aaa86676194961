"""``usvnav plan METHOD``: one mission, by a trained generalist or a classical planner (:func:`usvnav.api.plan`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from usvnav.cli.common import SUMMARIES, CliError, add_sea_flags, bounded_int, finite, positive_float, step_px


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
        help="start on a georeferenced map (WGS84; compass bearing, clockwise from north)",
    )
    pn.add_argument("--goal-geo", type=finite, nargs=2, metavar=("LAT", "LON"), help="goal on a georeferenced map")
    pn.add_argument("--goal-half-m", type=positive_float, metavar="M", help="goal area half-size in metres")
    psrc = pn.add_mutually_exclusive_group()
    psrc.add_argument(
        "--scenario", help="a paper experiment (sets map and speed; `usvnav train single --help` lists them)"
    )
    psrc.add_argument("--map", help="named map or a .png/.npy file (default: complex)")
    pn.add_argument(
        "--speed", type=step_px, help="step length (px): the policy's for rl, the turn-feasibility count's for fmm, "
        "astar and apf (time-optimal sails at the vessel's speed)",
    )  # fmt: skip
    pn.add_argument(
        "--margin",
        type=bounded_int(0, 1000, "a whole number of px"),
        help="fmm, astar, apf, time-optimal: inflate land by this many px before planning (default 2)",
    )
    pn.add_argument(
        "--lookahead",
        type=bounded_int(0, 1000, "a whole number of steps"),
        metavar="STEPS",
        help=f"rl: simulate each move this many steps ahead before deciding (default {LOOKAHEAD}; 0: the policy alone)",
    )
    pn.add_argument("--json", type=Path, help="write the path JSON (the shape of usvnav eval)")
    pn.add_argument("--plot", type=Path, help="write the path figure")
    add_sea_flags(pn, "time-optimal", vessel_default=None, shown="otter")
    pn.add_argument("--depart-h", type=finite, metavar="H", help="time-optimal: departure time (h; default 0)")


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
        "policy": args.policy, "lookahead": args.lookahead, "margin": args.margin, "current": args.current,
        "wind": args.wind, "vessel": args.vessel, "depart_h": args.depart_h,
    }  # fmt: skip
    given = {k: v for k, v in options.items() if v is not None}
    unused = [f"--{k.replace('_', '-')}" for k in given if k not in METHOD_OPTIONS[args.method]]
    if args.method == "time-optimal" and args.speed is not None:
        unused.insert(0, "--speed (the vessel sails at its own)")
    if unused:
        raise CliError(f"{', '.join(unused)}: not an option of {args.method} planning")
    route = api.plan(args.scenario or args.map or DEFAULT_MAP, start, goal, args.method, speed=args.speed,
                     goal_half=goal_half, **given)  # fmt: skip
    if args.json:
        route.to_json(args.json)
    if args.plot:
        title = f"{route.result['map']}: {'generalist' if args.method == 'rl' else args.method}"
        route.plot(args.plot, title=title)
    print(route.summary())
    return 0 if route.success else 1


def _scenario_map(name: str) -> str:
    from usvnav.experiments.scenarios import SCENARIOS

    return SCENARIOS[name].map
