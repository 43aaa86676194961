"""The ``usvnav`` command line: thin commands over the library (README, "Command line").

Every error a user can cause prints one line ``usvnav: error: ...`` and exits with status 2; set
``USVNAV_DEBUG=1`` to see the traceback instead.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from pathlib import Path
from typing import Any, NoReturn

from usvnav.maps.grid import MapError
from usvnav.validate import MAX_STEP_PX as MAX_SIDE

EXIT_USAGE = 2
EXIT_DIVERGED = 3
"""`usvnav train` stopped because the loss or the weights became non-finite (the last checkpoint is intact)."""


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        print(f"usvnav: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _number(text: str, kind: type, ok: Any, what: str) -> Any:
    """Parse an option value as ``kind`` (int or float, finite) that satisfies ``ok``, else one clear line."""
    try:
        v = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if not (math.isfinite(v) and ok(v)):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return v


def _positive_float(text: str) -> float:
    result: float = _number(text, float, lambda v: v > 0, "a positive number")
    return result


def _positive_int(text: str) -> int:
    result: int = _number(text, int, lambda v: v >= 1, "a positive integer")
    return result


def _finite(text: str) -> float:
    result: float = _number(text, float, lambda v: True, "a finite number")
    return result


def _bounded_int(lo: int, hi: int, what: str) -> Any:
    def parse(text: str) -> int:
        result: int = _number(text, int, lambda v: lo <= v <= hi, f"{what} from {lo} to {hi}")
        return result

    return parse


def _seed(text: str) -> int:
    result: int = _number(text, int, lambda v: v >= 0, "a non-negative integer")
    return result


def _train_parser(t: argparse.ArgumentParser, kind: str) -> None:
    """``usvnav train KIND``: the run options, then one flag per setting of the task (``usvnav.flags``)."""
    from usvnav.envs import ENV_CONFIGS
    from usvnav.experiments.scenarios import SCENARIOS
    from usvnav.flags import add_setting_flags
    from usvnav.presets import PRESETS

    if ENV_CONFIGS[kind].uses_map:
        src = t.add_mutually_exclusive_group()
        own = ", ".join(sorted(n for n, sc in SCENARIOS.items() if sc.kind == kind))
        src.add_argument(
            "--scenario",
            choices=sorted(SCENARIOS),
            help=f"a paper experiment (its map, speed and learning aids): {own}",
        )
        src.add_argument("--map", help="named map (usvnav maps list) or a .png/.npy file")
    else:
        t.set_defaults(scenario=None, map=None)
    presets = ["usvnav", *(n for n, p in PRESETS.items() if p["kind"] == kind)]
    t.add_argument("--preset", choices=presets, help="hyperparameter set (default: usvnav)")
    t.add_argument("--out", type=Path, help="run directory to create")
    t.add_argument("--resume", type=Path, metavar="RUN", help="continue an interrupted run from its checkpoint")
    t.add_argument(
        "--checkpoint-every",
        type=_positive_float,
        default=60.0,
        metavar="SECONDS",
        help="checkpoint interval in seconds (default 60)",
    )
    t.add_argument("--quiet", action="store_true", help="no progress display")
    t.add_argument("--tensorboard", action="store_true", help="also log scalars to RUN/tensorboard")
    settings = t.add_argument_group("settings (a scenario's own apply unless given)")
    t.set_defaults(setting_dests=add_setting_flags(settings, kind))  # type: ignore[arg-type]


def _plan_parser(sub: Any) -> None:
    """``usvnav plan rl|fmm|astar|apf``: one mission, by a trained generalist or a classical planner."""
    from usvnav.experiments.scenarios import SCENARIOS
    from usvnav.rollout import LOOKAHEAD

    pn = sub.add_parser(
        "plan", help="plan one mission: a trained generalist (rl), fast marching or an 8-connected grid path"
    )
    pn.add_argument(
        "method",
        choices=["rl", "fmm", "astar", "apf", "time-optimal"],
        help="rl (the shipped generalist), fmm, astar, apf, or time-optimal (the fastest route in a current)",
    )
    pn.add_argument(
        "--policy", type=Path, metavar="RUN", help="generalist run directory (rl; default: the shipped one)"
    )
    pn.add_argument(
        "--start", type=_finite, nargs=3, metavar=("X", "Y", "HEADING_DEG"), help="start (px, deg CCW from +x)"
    )
    pn.add_argument("--goal", type=_finite, nargs=2, metavar=("X", "Y"), help="goal centre (px)")
    pn.add_argument("--goal-half", type=_positive_float, metavar="PX", help="goal area half-size (default 10)")
    pn.add_argument(
        "--start-geo",
        type=_finite,
        nargs=3,
        metavar=("LAT", "LON", "BEARING_DEG"),
        help="start on a georeferenced map (WGS84; compass bearing, clockwise from north)",
    )
    pn.add_argument("--goal-geo", type=_finite, nargs=2, metavar=("LAT", "LON"), help="goal on a georeferenced map")
    pn.add_argument("--goal-half-m", type=_positive_float, metavar="M", help="goal area half-size in metres")
    psrc = pn.add_mutually_exclusive_group()
    psrc.add_argument("--scenario", choices=sorted(SCENARIOS), help="a paper experiment (sets map and speed)")
    psrc.add_argument("--map", help="named map or a .png/.npy file (default: complex)")
    pn.add_argument(
        "--speed",
        type=lambda t: _number(t, float, lambda v: 0.1 <= v <= MAX_SIDE, f"a step length of 0.1 to {MAX_SIDE} px"),
        help="step length (px): the policy's speed for rl, the feasibility count's for the planners",
    )
    pn.add_argument(
        "--margin",
        type=_bounded_int(0, 1000, "a whole number of px"),
        default=2,
        help="inflate land by this many px before planning (default 2)",
    )
    pn.add_argument(
        "--lookahead",
        type=_bounded_int(0, 1000, "a whole number of steps"),
        default=LOOKAHEAD,
        metavar="STEPS",
        help=f"rl: simulate each move this many steps ahead before deciding (default {LOOKAHEAD}; 0: the policy alone)",
    )
    pn.add_argument("--json", type=Path, help="write the path JSON (the shape of usvnav eval)")
    pn.add_argument("--plot", type=Path, help="write the path figure")
    pn.add_argument(
        "--current", metavar="SPEC", help="time-optimal: the current (uniform:SPEED,DIR, vortices:N,SEED[,EDGE], "
        "tidal:PEAK,flood|ebb|HOURS, file:PATH; m/s, degrees true it flows to)",
    )  # fmt: skip
    pn.add_argument("--wind", metavar="SPEED,DIR", help="time-optimal: wind (m/s, degrees it blows from): leeway")
    pn.add_argument(
        "--vessel", choices=["paper", "otter"], default="otter", help="time-optimal: the vessel's speed (default otter)"
    )
    pn.add_argument("--depart-h", type=_finite, default=0.0, metavar="H", help="time-optimal: departure time (h)")


def _bench_parser(sub: Any) -> None:
    """``usvnav bench SUITE``: a fixed-seed mission suite, every method on the same missions."""
    from usvnav.experiments.bench import CALM_METHODS, METHODS, SEA_METHODS

    bn = sub.add_parser("bench", help="a fixed-seed mission suite on unseen maps, every method on the same missions")
    bn.add_argument(
        "suite", choices=["generated", "paper", "harbours"], help="mission set: generated maps, the paper's, harbours"
    )
    bn.add_argument(
        "--n", type=_bounded_int(1, 100_000, "a number of missions"), default=200, help="missions (default 200)"
    )
    bn.add_argument("--methods", help=f"comma-separated: {', '.join(METHODS)} (default {','.join(CALM_METHODS)}; in a "
                    f"current {','.join(SEA_METHODS)})")  # fmt: skip
    bn.add_argument(
        "--policy", type=Path, metavar="RUN", help="generalist run directory (rl; default: the shipped one)"
    )
    bn.add_argument("--maps", nargs="*", default=None, help="more harbour maps (names or files) for 'harbours'")
    bn.add_argument("--seed", type=_seed, default=0, help="seed of the mission set (default 0)")
    bn.add_argument("--out", type=Path, required=True, help="folder for results.json and RESULTS.md")
    bn.add_argument(
        "--current", metavar="SPEC", help="sail every plan in this current (uniform:SPEED,DIR, vortices:N,SEED[,EDGE], "
        "tidal:PEAK,flood|ebb|HOURS, file:PATH), judged against time-optimal",
    )  # fmt: skip
    bn.add_argument("--wind", metavar="SPEED,DIR", help="with it this wind (m/s, degrees it blows from): leeway")
    bn.add_argument("--vessel", choices=["paper", "otter"], default="otter",
                    help="the vessel model in a current (default otter)")  # fmt: skip


def _maps_parser(sub: Any) -> None:
    """``usvnav maps list|show|build``."""
    m = sub.add_parser("maps", help="list, show and export maps")
    msub = m.add_subparsers(dest="maps_command", required=True, parser_class=_Parser)
    msub.add_parser("list", help="the named maps")
    ms = msub.add_parser("show", help="render or export one map")
    ms.add_argument("name", help="named map or a .png/.npy file")
    ms.add_argument("--png", type=Path, help="write the map as a north-up black/white PNG")
    ms.add_argument("--npy", type=Path, help="write occ[iy, ix] (row 0 = south, True = obstacle) as .npy")
    ms.add_argument("--figure", type=Path, help="write a figure with the start and the goal area")
    ms.add_argument(
        "--current", metavar="SPEC", help="draw this current field (--png F: the figure): uniform:SPEED,DIR, "
        "vortices:N,SEED[,EDGE], tidal:PEAK,flood|ebb|HOURS or file:PATH",
    )  # fmt: skip
    ms.add_argument("--wind", metavar="SPEED,DIR", help="with --current: add the leeway drift of this wind")
    ms.add_argument("--time-h", type=_finite, default=0.0, metavar="H", help="the field's time (h; default 0)")
    mb = msub.add_parser("build", help="rasterise a real coastline (needs: pip install 'usvnav[harbour]')")
    mb.add_argument("name", help="map name; a shipped preset (portsmouth, plymouth) is rebuilt from its own bbox")
    mb.add_argument(
        "--bbox",
        type=_finite,
        nargs=4,
        metavar=("LAT_MIN", "LAT_MAX", "LON_MIN", "LON_MAX"),
        help="the map's extent in degrees (WGS84); required for a new map",
    )
    mb.add_argument(
        "--size", type=_bounded_int(16, MAX_SIDE, "pixels per side"), default=None, help="pixels per side (default 500)"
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
        type=_finite,
        nargs=3,
        metavar=("LAT", "LON", "BEARING"),
        help="mission start (compass bearing in degrees)",
    )
    mb.add_argument("--goal", type=_finite, nargs=2, metavar=("LAT", "LON"), help="mission goal")
    mb.add_argument("--goal-half-m", type=_positive_float, default=200.0, help="goal area half-size (m)")
    mb.add_argument("--out", type=Path, default=Path("."), help="folder for NAME.png and NAME.json")


def _sweep_parser(sub: Any) -> None:
    """``usvnav sweep``: scenarios x settings x seeds on Ray, each trial a run directory."""
    sw = sub.add_parser(
        "sweep", help="scenarios x settings x seeds as Ray tasks, each trial a run (pip install 'usvnav[sweep]')"
    )
    sw.add_argument("--config", type=Path, metavar="TOML", help="a sweep file (its keys as the flags; flags win)")
    sw.add_argument("--out", type=Path, help="sweep folder (re-run it to finish an interrupted sweep)")
    sw.add_argument("--scenarios", help="comma-separated paper scenarios (default fig10a,fig10b,fig10c,fig10d)")
    sw.add_argument("--seeds", help="seeds: 0-9, 0,3,7 or 0-2,10 (default 0-9)")
    sw.add_argument("--set", action="append", metavar="KEY=V1,V2", help="sweep a setting over values (repeatable)")
    sw.add_argument(
        "--episodes", type=_bounded_int(1, 100_000_000, "a number of episodes"), help="episode budget of every trial"
    )
    sw.add_argument("--address", help="a running Ray cluster: auto or HOST:PORT (default: a local Ray for the sweep)")
    sw.add_argument("--cpus-per-trial", type=_bounded_int(1, 1024, "a number of CPUs"), help="CPUs per trial (1)")
    sw.add_argument("--retries", type=_bounded_int(0, 100, "a number of retries"), help="reruns of a dead worker (3)")
    sw.add_argument(
        "--checkpoint-every",
        type=_positive_float,
        metavar="SECONDS",
        help="checkpoint interval of every trial: what a retried trial loses at most (default 60)",
    )
    sw.add_argument("--quiet", action="store_true", help="no progress display")


def build_parser() -> argparse.ArgumentParser:

    p = _Parser(prog="usvnav", description="Deep-RL path planning for unmanned surface vehicles.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    t = sub.add_parser("train", help="train a DQN policy and write a run directory")
    kinds = t.add_subparsers(dest="kind", required=True, parser_class=_Parser)
    for kind, what in (
        ("single", "one USV on one map and mission"),
        ("formation", "a three-USV leader-follower formation on one map and mission"),
        ("generalist", "one USV policy for any map and mission (generated maps, range sensors)"),
    ):
        _train_parser(kinds.add_parser(kind, help=f"train {what}"), kind)

    e = sub.add_parser("eval", help="greedy rollout of a trained run from its scenario start")
    e.add_argument("run", type=Path, help="run directory (from usvnav train)")
    e.add_argument("--json", type=Path, help="write the rollout JSON here (default RUN/eval.json)")
    e.add_argument("--plot", type=Path, help="write the trajectory figure here (default RUN/trajectory.png)")
    e.add_argument("--vessel", choices=["paper", "otter"], help="evaluate with this vessel model (default: the run's)")
    e.add_argument("--current", metavar="SPEC", help="evaluate in this current (default: the run's; a run trained "
                   "in calm water has no input for one): uniform:SPEED,DIR, vortices:N,SEED[,EDGE], "
                   "tidal:PEAK,flood|ebb|HOURS, file:PATH")  # fmt: skip
    e.add_argument("--wind", metavar="SPEED,DIR", help="evaluate in this wind (m/s, degrees it blows from): leeway")

    pl = sub.add_parser("plot", help="training curve and trajectory figures of a run")
    pl.add_argument("run", type=Path, help="run directory (from usvnav train)")
    pl.add_argument("--window", type=_positive_int, default=1000, help="moving-average window (episodes)")

    _maps_parser(sub)

    ex = sub.add_parser("export", help="georeferenced paths of a run: GeoJSON, QGC WPL 110 mission, CSV")
    ex.add_argument("run", type=Path, help="run directory (from usvnav train)")
    ex.add_argument("--geojson", type=Path, help="write the route as GeoJSON (lon/lat; georeferenced maps)")
    ex.add_argument("--waypoints", type=Path, help="ArduPilot / QGroundControl mission (QGC WPL 110)")
    ex.add_argument("--csv", type=Path, help="write the route as CSV (px, and lat/lon and metres where georeferenced)"
                    " with the heading command of every step")  # fmt: skip
    ex.add_argument("--speed-mps", type=_positive_float, metavar="M/S",
                    help="the vessel's speed: times in the CSV, a speed command in the mission")  # fmt: skip

    _plan_parser(sub)
    _bench_parser(sub)
    _sweep_parser(sub)

    rp = sub.add_parser("reproduce", help="every paper scenario with the baselines, as DIR/REPORT.md")
    budget = rp.add_mutually_exclusive_group()
    budget.add_argument("--quick", action="store_true", help="capped budgets, about 10-12 minutes on 2 cores (default)")
    budget.add_argument("--full", action="store_true", help="the paper's episode budgets")
    rp.add_argument("--out", type=Path, required=True, help="report folder (an interrupted report resumes)")
    seeds = rp.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=_seed, default=0, help="training seed of every scenario (default 0)")
    seeds.add_argument(
        "--seeds",
        type=_bounded_int(2, 1000, "a number of seeds"),
        metavar="N",
        help="every scenario on seeds 0..N-1, trained as a Ray sweep, each clause counted over them",
    )
    rp.add_argument("--address", help="with --seeds: a running Ray cluster (auto or HOST:PORT)")

    d = sub.add_parser("demo", help="train the default scenario (Fig. 10d) from scratch and write its figures")
    d.add_argument(
        "--out", type=Path, default=Path("demo-out"), help="folder for the demo's figures (default demo-out)"
    )
    d.add_argument("--seed", type=_seed, default=0, help="seed (default 0)")
    return p


# ------------------------------------------------------------------------------------------------ commands
def cmd_maps(args: argparse.Namespace) -> int:
    from usvnav.maps import NAMED_MAPS, load_map, save_npy, save_png
    from usvnav.plots import plot_map

    if args.maps_command == "list":
        from usvnav.maps.harbour import HARBOUR_PRESETS

        for name, spec in NAMED_MAPS.items():
            print(f"{name:14s} {spec.size} x {spec.size} px  {spec.description}")
        for name, hp in HARBOUR_PRESETS.items():
            print(f"{name:14s} {hp.size} x {hp.size} px  {hp.description} [{hp.source}, georeferenced]")
        return 0
    if args.maps_command == "build":
        return _maps_build(args)
    grid = load_map(args.name)
    if args.current or args.wind:
        from usvnav.maps.currents import parse_current

        field = parse_current(args.current, grid, args.wind)
        if not (args.png or args.figure):
            raise CliError("--current draws a figure: give --png F")
        out = args.png or args.figure
        title = f"{grid.name}: {field.spec} at {args.time_h:g} h"  # type: ignore[union-attr]
        plot_map(grid, out, title=title, current=field, t=3600.0 * args.time_h)
        print(f"wrote {out} (speed at most {field.max_speed():.2f} m/s)")  # type: ignore[union-attr]
        return 0
    if args.png:
        save_png(grid, args.png)
        print(f"wrote {args.png}")
    if args.npy:
        save_npy(grid, args.npy)
        print(f"wrote {args.npy}")
    if args.figure:
        plot_map(grid, args.figure)
        print(f"wrote {args.figure}")
    if not (args.png or args.npy or args.figure):
        obstacles = float(grid.occ.mean())
        s = grid.scenario
        print(f"{grid.name}: {grid.width} x {grid.height} px, {obstacles:.1%} obstacle, {grid.metres_per_px:g} m/px")
        if s:
            print(f"start {s.start[:2]} heading {math.degrees(s.start[2]):.0f} deg; goal {s.goal} +/- {s.goal_half:g}")
    return 0


def _maps_build(args: argparse.Namespace) -> int:
    from usvnav.maps.harbour import HARBOUR_PRESETS, BBox, build_harbour, with_geo_scenario
    from usvnav.maps.io import save_png

    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", args.name) or ".." in args.name:
        raise CliError(f"map name {args.name!r} must be a plain file name (letters, digits, '-', '_', '.')")
    preset = HARBOUR_PRESETS.get(args.name)
    if args.bbox is None and preset is None:
        raise CliError(f"--bbox LAT_MIN LAT_MAX LON_MIN LON_MAX is required for a new map {args.name!r}")
    bbox = BBox(*args.bbox) if args.bbox is not None else preset.bbox  # type: ignore[union-attr]
    size = args.size or (preset.size if preset else 500)
    source = args.source or (preset.source if preset else "gshhg")
    for lat in (bbox.lat_min, bbox.lat_max, *(v[0] for v in (args.start, args.goal) if v)):
        if not -90 <= lat <= 90:
            raise CliError(f"latitude {lat:g} is outside -90..90")
    grid = build_harbour(args.name, bbox, size, source, args.licence)
    start = tuple(args.start) if args.start else (preset.start if preset and args.bbox is None else None)
    goal = tuple(args.goal) if args.goal else (preset.goal if preset and args.bbox is None else None)
    if (start is None) != (goal is None):
        raise CliError("give both --start and --goal, or neither")
    if start is not None and goal is not None:
        half = preset.goal_half_m if preset and args.bbox is None and not args.start else args.goal_half_m
        grid = with_geo_scenario(grid, start, goal, half)  # type: ignore[arg-type]
    out = args.out / f"{args.name}.png"
    save_png(grid, out)
    crs = (grid.georef or {}).get("crs")
    print(
        f"wrote {out} and {out.with_suffix('.json')} ({grid.metres_per_px:.2f} m/px, {crs}, {grid.occ.mean():.0%} land)"
    )
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from usvnav.evaluate import evaluate_run
    from usvnav.export import export

    if not (args.geojson or args.waypoints or args.csv):
        raise CliError("nothing to export: give --geojson, --waypoints and/or --csv")
    result, grid = evaluate_run(args.run)
    if args.speed_mps is not None and grid.metres_per_px == 1.0 and grid.georef is None:
        raise CliError(f"--speed-mps needs a map with a scale in metres; {result['map']!r} has none")
    for path in export(result, grid.metres_per_px, args.geojson, args.waypoints, args.csv, args.speed_mps):
        print(f"wrote {path}")
    return 0


def _train_config(args: argparse.Namespace) -> Any:
    """Defaults, the preset, the scenario's settings, then the flags given."""
    from usvnav.config import resolve_config
    from usvnav.experiments.scenarios import scenario
    from usvnav.flags import given_settings

    given = given_settings(args, args.setting_dests)
    settings: dict[str, Any] = {"map": args.map}
    if args.scenario:
        sc = scenario(args.scenario)
        if sc.kind != args.kind:
            raise CliError(f"scenario {args.scenario} is a {sc.kind} scenario, not {args.kind}")
        if given.get("mode", sc.mode) != sc.mode:
            raise CliError(f"scenario {args.scenario} is {sc.mode}-shape; drop --mode {given['mode']}")
        settings = sc.settings_for(given.get("algo"))
    try:
        return resolve_config(args.kind, args.preset, {**settings, **given})
    except ValueError as exc:
        raise CliError(_name_the_flag(str(exc), given, args.kind)) from None


def _name_the_flag(message: str, given: dict[str, Any], kind: str) -> str:
    """A config error about a setting the user gave starts with that setting's flag."""
    from usvnav.config import train_leaves

    name = message.split(" ", 1)[0]
    if name not in given:
        return message
    flags = {f.name: f.metadata.get("flag", f.name) for _, f, _ in train_leaves(kind)}
    return f"--{flags.get(name, name).replace('_', '-')}: {message}"


def _resume_config(args: argparse.Namespace) -> Any:
    from dataclasses import replace

    from usvnav.flags import given_settings
    from usvnav.runs import load_config

    given = [f"--{k.replace('_', '-')}" for k in given_settings(args, args.setting_dests) if k != "episodes"]
    given += [f"--{k}" for k in ("scenario", "map", "preset") if getattr(args, k) is not None]
    if args.out is not None or given:
        raise CliError(f"--resume continues the run with its own config; drop {', '.join(given) or '--out'}")
    cfg = load_config(args.resume)
    if cfg.kind != args.kind:
        raise CliError(f"run {args.resume} is a {cfg.kind} run, not {args.kind}")
    if args.episodes is not None:
        cfg = replace(cfg, episodes=args.episodes)
    return cfg


def _check_mission(cfg: Any) -> None:
    """The run's map loads and has a mission that can be sailed (start in open water, goal reachable)."""
    from usvnav.maps import check_scenario

    grid = cfg.load_grid()
    if grid.scenario is None:
        raise CliError(
            f"map {grid.name!r} has no mission: give --start X Y HEADING_DEG and --goal X Y [--goal-half PX] "
            f"(px; or a sidecar {grid.name}.json with a 'scenario' beside the map file)"
        )
    check_scenario(grid, grid.scenario)


def cmd_train(args: argparse.Namespace) -> int:
    from usvnav import runs
    from usvnav.evaluate import finish_run
    from usvnav.population import MemberFailed
    from usvnav.train import TrainingDiverged, TrainingInterrupted, train

    if args.resume is not None:
        cfg, run = _resume_config(args), args.resume
    else:
        if args.out is None:
            raise CliError("--out RUN_DIR is required (or --resume RUN to continue a run)")
        cfg, run = _train_config(args), args.out
        if cfg.env.uses_map:
            _check_mission(cfg)  # fail before creating anything
        if (run / runs.CONFIG).exists():
            raise CliError(f"run directory {run} already holds a run; choose another --out or use --resume")
    try:
        summary = train(
            cfg,
            run,
            progress=not args.quiet,
            resume=args.resume is not None,
            checkpoint_every_s=args.checkpoint_every,
            tensorboard=args.tensorboard,
        )
    except TrainingInterrupted as exc:
        print(f"usvnav: {exc}; continue with: usvnav train {cfg.kind} --resume {run}", file=sys.stderr)
        return 128 + exc.signum
    except TrainingDiverged as exc:
        print(f"usvnav: error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except MemberFailed as exc:  # the other members stopped after their checkpoints
        print(f"usvnav: error: {exc}; continue with: usvnav train {cfg.kind} --resume {run}", file=sys.stderr)
        return EXIT_DIVERGED if exc.kind == "TrainingDiverged" else EXIT_USAGE
    except OSError as exc:  # a full disk, a vanished folder: every file is written atomically, the old ones stand
        if isinstance(exc, FileExistsError | FileNotFoundError | PermissionError) or os.environ.get("USVNAV_DEBUG"):
            raise
        where = f" ({exc.filename})" if exc.filename else ""
        raise CliError(
            f"cannot write the run{where}: {exc.strerror or exc}; its last checkpoint and the metrics rows before it "
            f"are intact (continue with: usvnav train {cfg.kind} --resume {run})"
        ) from None
    result = finish_run(run)
    verdict = "solved" if summary.solved else "not solved within the budget"
    if summary.members:  # the kept member's verdict and episodes; steps and time over the whole population
        verdict += f" (kept member {summary.member} of a population of {len(summary.members)}; its episodes)"
    print(
        f"{verdict}: {summary.episodes} episodes, {summary.env_steps} env steps, {summary.wall_s:.1f} s "
        f"({summary.env_steps_per_s:,.0f} env steps/s, replay ratio {summary.replay_ratio:g})"
    )
    print(f"greedy rollout: {_describe(result)}")
    print(f"run directory: {run}")
    return 0


def _describe(result: dict[str, Any]) -> str:
    if "success_rate" in result:
        return (
            f"{result['success_rate']:.1%} of {result['missions']} held-out missions arrive collision-free, "
            f"{result['collision_rate']:.1%} collide, {result['mean_steps']:.1f} steps on average"
        )
    m = result["metrics"]
    outcome = "success" if result["success"] else ("collision" if result["collision"] else "no arrival")
    metres = f" ({m['path_length_m']:.1f} m)" if result.get("metres_per_px", 1.0) != 1.0 else ""
    text = (
        f"{outcome} in {result['steps']} steps, leader path {m['path_length_px']:.1f} px{metres}, "
        f"min clearance {m['min_clearance_px']:.1f} px"
    )
    if result.get("kind") == "formation":
        text += (
            f", all pairs in range on {m['fraction_steps_all_pairs_in_range']:.0%} of steps, "
            f"min vessel gap {m['min_inter_vessel_distance_px']:.1f} px"
        )
        if "reform" in m:  # eval JSONs written before the re-forming metrics lack it
            r = m["reform"]
            text += (
                f", {len(r['deformations'])} deformations, "
                f"{'re-formed' if r['re_formed'] else 'not re-formed'}"
                f"{', arrives in shape' if r['arrives_in_shape'] else ', arrives out of shape'}"
            )
        text += f"; {'solves' if m.get('solved', result['success']) else 'does not solve'} the task"
    return text


def cmd_eval(args: argparse.Namespace) -> int:
    from usvnav.evaluate import write_eval

    sea = {"vessel": args.vessel, "current": args.current, "wind": args.wind}
    if any(sea.values()) and args.json is None:
        raise CliError("evaluating in another sea than the run's: give --json F (RUN/eval.json keeps the run's own)")
    if any(sea.values()) and args.plot is None:
        args.plot = args.json.with_suffix(".png")
    result = write_eval(args.run, args.json, args.plot, sea)
    print(_describe(result))
    print(f"wrote {args.json or args.run / 'eval.json'} and {args.plot or args.run / 'trajectory.png'}")
    solved = result["metrics"]["solved"] if "metrics" in result else result["success_rate"] >= 0.97
    return 0 if solved else 1


def cmd_plot(args: argparse.Namespace) -> int:
    from usvnav import runs
    from usvnav.plots import plot_training_curve

    runs.load_config(args.run)
    metrics = args.run / runs.METRICS
    if not metrics.is_file():
        raise CliError(f"{metrics} not found")
    plot_training_curve(metrics, args.run / "training_curve.png", window=args.window)
    print(f"wrote {args.run / 'training_curve.png'}")
    if (args.run / runs.POLICY).is_file():
        cmd_eval(argparse.Namespace(run=args.run, json=None, plot=None, vessel=None, current=None, wind=None))
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from usvnav.envs import ENV_CONFIGS
    from usvnav.experiments.scenarios import scenario
    from usvnav.io import atomic_write_json
    from usvnav.maps import DEFAULT_MAP, load_map
    from usvnav.planners import apf_plan, fmm_plan, grid_plan, plan_json
    from usvnav.plots import plot_trajectories

    map_name, speed, task = args.map or DEFAULT_MAP, args.speed, ENV_CONFIGS["single"]
    if args.scenario:
        sc = scenario(args.scenario)
        map_name, speed, task = sc.map, speed or sc.speed, ENV_CONFIGS[sc.kind]
    max_turn = task.max_turn_deg
    default_speed = float(getattr(task(), "speed", 30.0)) if task.uses_map else 30.0
    if args.margin < 0:
        raise CliError(f"--margin must be >= 0, got {args.margin}")
    grid = load_map(map_name)
    mission = _mission(args, grid, map_name)
    if args.method == "rl":
        return _plan_rl(args, grid, mission, map_name, speed)
    if args.method == "time-optimal":
        return _plan_time_optimal(args, grid, mission, map_name)
    if args.current or args.wind:
        raise CliError("--current and --wind apply to time-optimal planning only")
    plan = {"fmm": fmm_plan, "astar": grid_plan, "apf": apf_plan}[args.method](grid, mission, margin=args.margin)
    result = plan_json(grid, mission, plan, map_name, speed or default_speed, max_turn)
    if args.json:
        atomic_write_json(args.json, result, indent=1)
    if args.plot:
        plot_trajectories(grid, result, args.plot, title=f"{map_name}: {args.method}")
    m = result["metrics"]
    outcome = "success" if result["success"] else ("collision" if result["collision"] else "no path")
    print(
        f"{args.method}: {outcome}, path {m['path_length_px']:.1f} px ({m['ratio_to_geodesic']:.3f} x geodesic "
        f"{m['geodesic_px']:.1f} px), min clearance {m['min_clearance_px']:.1f} px, "
        f"{m['infeasible_turns']} turns over {max_turn:g} deg at {result['speed']:g} px/step, "
        f"planned in {m['planning_s'] * 1000:.0f} ms"
    )
    return 0 if result["success"] else 1


def _plan_time_optimal(args: argparse.Namespace, grid: Any, mission: Any, map_name: str) -> int:
    """``usvnav plan time-optimal``: Zermelo's problem on the map (:func:`usvnav.planners.time_optimal_plan`)."""
    from usvnav.envs.vessel import VESSELS
    from usvnav.io import atomic_write_json
    from usvnav.maps.currents import parse_current
    from usvnav.planners import time_optimal_json, time_optimal_plan
    from usvnav.plots import plot_trajectories

    field = parse_current(args.current, grid, args.wind)
    vessel = VESSELS[args.vessel]
    plan = time_optimal_plan(grid, mission, field, vessel.speed_mps, 3600.0 * args.depart_h, margin=args.margin)
    result = time_optimal_json(grid, mission, plan, map_name, vessel.name, args.current, args.wind)
    if args.json:
        atomic_write_json(args.json, result, indent=1)
    if args.plot:
        plot_trajectories(grid, result, args.plot, title=f"{map_name}: time-optimal")
    m = result["metrics"]
    if not plan.success:
        print(f"time-optimal: {plan.reason}")
        return 1
    print(
        f"time-optimal: arrives after {m['arrival_time_s'] / 60:.1f} min ({vessel.name}, "
        f"{vessel.speed_mps:g} m/s through the water, {args.current or 'calm water'}), path "
        f"{m['path_length_px']:.1f} px in {len(plan.points) - 1} legs, planned in {plan.planning_s * 1000:.0f} ms"
    )
    return 0


def _mission(args: argparse.Namespace, grid: Any, map_name: str) -> Any:
    """The mission of ``plan``: ``--start`` / ``--goal``, else the map's own; checked on water and connected."""
    from dataclasses import replace

    from usvnav.maps.generate import check_scenario
    from usvnav.maps.grid import Scenario

    if args.start_geo is not None or args.goal_geo is not None:
        if args.start_geo is None or args.goal_geo is None:
            raise CliError("give both --start-geo LAT LON BEARING_DEG and --goal-geo LAT LON")
        if args.start is not None or args.goal is not None:
            raise CliError("give the mission in px (--start/--goal) or in lat/lon (--start-geo/--goal-geo), not both")
        if grid.georef is None or "transform" not in grid.georef:
            raise CliError(f"map {map_name!r} has no georeference: give --start X Y HEADING_DEG --goal X Y in px")
        from usvnav.maps.harbour import geo_scenario

        half_m = args.goal_half_m or 10.0 * grid.metres_per_px
        mission = geo_scenario(grid, tuple(args.start_geo), tuple(args.goal_geo), half_m)
        check_scenario(grid, mission, margin=2)
        return mission
    if (args.start is None) != (args.goal is None):
        raise CliError("give both --start X Y HEADING_DEG and --goal X Y, or neither")
    if args.start is None:
        if grid.scenario is None:
            raise CliError(f"map {map_name!r} has no mission of its own: give --start X Y HEADING_DEG --goal X Y")
        mission = grid.scenario if args.goal_half is None else replace(grid.scenario, goal_half=args.goal_half)
    else:
        x, y, heading = args.start
        mission = Scenario((x, y, math.radians(heading)), tuple(args.goal), args.goal_half or 10.0)
    check_scenario(grid, mission, margin=2)
    return mission


def _plan_rl(args: argparse.Namespace, grid: Any, mission: Any, map_name: str, speed: float | None) -> int:
    """``usvnav plan rl``: the generalist's greedy episode on one mission, as eval JSON (lat/lon when georeferenced)."""
    from usvnav.evaluate import plan_rl_json
    from usvnav.experiments.bench import _load_policy
    from usvnav.io import atomic_write_json
    from usvnav.plots import plot_trajectories

    agent, cfg = _load_policy(args.policy)
    _check_sailable(grid, mission, float(speed or 25.0))
    result = plan_rl_json(agent, cfg, grid, mission, map_name, float(speed or 25.0), args.lookahead)
    if args.json:
        atomic_write_json(args.json, result, indent=1)
    if args.plot:
        plot_trajectories(grid, result, args.plot, title=f"{map_name}: generalist")
    print(_describe_plan(result))
    return 0 if result["success"] else 1


def _check_sailable(grid: Any, mission: Any, speed: float) -> None:
    """A start heading from which every few moves at ``speed`` hit land is bad input (the vessel turns at most
    60 deg a step), not a planning failure."""
    import numpy as np

    from usvnav.envs.generalist import sailable
    from usvnav.experiments.bench import START_LOOKAHEAD
    from usvnav.maps.geometry import CollisionRaster

    x, y, phi = (np.array([v], np.float64) for v in mission.start)
    if not sailable(CollisionRaster.build(grid, 0), x, y, phi, np.array([speed]), START_LOOKAHEAD)[0]:
        raise CliError(
            f"start heading {math.degrees(mission.start[2]):.0f} deg faces land: no {START_LOOKAHEAD} moves of "
            f"{speed:g} px (turns of at most 60 deg) stay clear; give another heading or a lower --speed"
        )


def _describe_plan(result: dict[str, Any]) -> str:
    m = result["metrics"]
    outcome = "success" if result["success"] else ("collision" if result["collision"] else "no arrival")
    metres = f" ({m['path_length_m']:.0f} m)" if result.get("metres_per_px", 1.0) != 1.0 else ""
    return (
        f"rl on {result['map']}: {outcome} in {result['steps']} steps, path {m['path_length_px']:.1f} px{metres} "
        f"({m['ratio_to_geodesic']:.2f} x geodesic), min clearance {m['min_clearance_px']:.1f} px, "
        f"{m['decision_s_per_step'] * 1e6:.0f} us per decision"
        + (f" (looking {result['lookahead']} steps ahead)" if result.get("lookahead") else "")
    )


def cmd_bench(args: argparse.Namespace) -> int:
    from usvnav.experiments.bench import CALM_METHODS, METHODS, SEA_METHODS, Sea, bench

    sea = Sea(args.current, args.wind, args.vessel)
    default = SEA_METHODS if sea.active else CALM_METHODS
    methods = [m.strip() for m in (args.methods or ",".join(default)).split(",") if m.strip()]
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        raise CliError(f"unknown method(s) {unknown}; known: {', '.join(METHODS)}")
    summary = bench(args.suite, args.n, methods, args.policy, args.out, args.seed, args.maps, sea=sea)
    print((args.out / "RESULTS.md").read_text().rstrip())
    return 0 if summary else 1


def cmd_sweep(args: argparse.Namespace) -> int:
    from usvnav.experiments.sweep import SweepConfig, merge_settings, read_sweep_file, sweep

    spec = read_sweep_file(args.config) if args.config else {}
    out = args.out or (Path(spec.pop("out")) if isinstance(spec.get("out"), str) else None)
    address = args.address or spec.pop("address", None)
    spec.pop("out", None)
    if out is None:
        raise CliError('--out SWEEP is required (or out = "..." in the --config file)')
    for key in ("scenarios", "seeds", "episodes", "cpus_per_trial", "retries", "checkpoint_every"):
        if getattr(args, key) is not None:
            spec[key] = getattr(args, key)
    if args.set:
        spec["set"] = merge_settings(spec.get("set", {}), args.set)
    config = SweepConfig.from_mapping(spec, f"--config {args.config}" if args.config else "sweep")
    try:
        rows = sweep(config, out, address, progress=not args.quiet)
    except ConnectionError as exc:
        raise CliError(f"--address {address}: cannot reach a Ray cluster ({exc})") from None
    print((out / "summary.md").read_text().rstrip())
    print(f"{len(rows)} trials: {out}/results.csv, {out}/summary.md, {out}/profiles.png")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from usvnav.experiments.reproduce import reproduce

    def log(msg: str) -> None:
        print(f"[reproduce] {msg}", flush=True)

    if args.seeds:
        from usvnav.experiments.reproduce import reproduce_over_seeds

        report = reproduce_over_seeds(args.out, args.seeds, full=args.full, address=args.address, log=log)
    elif args.address:
        raise CliError("--address needs --seeds N (one seed trains in this process)")
    else:
        report = reproduce(args.out, full=args.full, seed=args.seed, log=log)
    print(f"wrote {report}")
    return 0


DEMO_MISSIONS = (("portsmouth", 20.0), ("poole", 20.0), ("plymouth", 20.0), ("complex", 50.0), ("simple", 30.0))
"""The demo's missions for the shipped generalist: each map's own, at its speed (px per step)."""


def cmd_demo(args: argparse.Namespace) -> int:
    import shutil

    from usvnav.evaluate import plan_rl_json
    from usvnav.experiments.bench import SHIPPED_POLICY, _load_policy
    from usvnav.io import atomic_write_json
    from usvnav.maps import NAMED_MAPS, load_map, named_map
    from usvnav.plots import plot_map, plot_trajectories
    from usvnav.rollout import LOOKAHEAD
    from usvnav.runs import POLICY

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    for name in NAMED_MAPS:
        plot_map(named_map(name), out / f"map-{name}.png")
    run, frun = out / f"fig10d-seed{args.seed}", out / f"fig14a-seed{args.seed}"
    for r in (run, frun):
        if (r / "config.json").exists():
            shutil.rmtree(r)  # the demo's own output, recreated each time
    print("training a single USV on the complex map at 50 px/step (paper Fig. 10d) from scratch ...")
    cmd_train(
        build_parser().parse_args(
            ["train", "single", "--scenario", "fig10d", "--seed", str(args.seed), "--out", str(run)]
        )
    )
    print("training a flexible three-USV formation on the simple map (paper Fig. 14a) from scratch ...")
    cmd_train(
        build_parser().parse_args(
            ["train", "formation", "--scenario", "fig14a", "--seed", str(args.seed), "--out", str(frun)]
        )
    )
    if (SHIPPED_POLICY / POLICY).is_file():
        # After the trainings: the ray caster's and torch's thread pools would slow the numpy learner down.
        print("planning harbour and paper missions with the shipped generalist policy (no training) ...")
        agent, cfg = _load_policy(None)
        for name, speed in DEMO_MISSIONS:
            grid = load_map(name)
            result = plan_rl_json(agent, cfg, grid, grid.scenario, name, speed, LOOKAHEAD)  # type: ignore[arg-type]
            atomic_write_json(out / f"plan-{name}.json", result, indent=1)
            plot_trajectories(grid, result, out / f"plan-{name}.png", title=f"{name}: shipped generalist")
            print(f"  {_describe_plan(result)}")
    print("planning Portsmouth's mission for an Otter USV at peak ebb and peak flood (time-optimal) ...")
    for phase in ("ebb", "flood"):
        files = [
            "--json",
            str(out / f"plan-portsmouth-{phase}.json"),
            "--plot",
            str(out / f"plan-portsmouth-{phase}.png"),
        ]
        cmd_plan(build_parser().parse_args(["plan", "time-optimal", "--map", "portsmouth", "--current",
                                            f"tidal:2.5,{phase}", *files]))  # fmt: skip
    print(
        f"figures: {out}/plan-*.png, {run}/trajectory.png, {run}/training_curve.png, {frun}/trajectory.png, "
        f"{frun}/pair_distances.png, {out}/map-*.png"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handlers = {
        "maps": cmd_maps,
        "train": cmd_train,
        "eval": cmd_eval,
        "plot": cmd_plot,
        "plan": cmd_plan,
        "reproduce": cmd_reproduce,
        "bench": cmd_bench,
        "sweep": cmd_sweep,
        "export": cmd_export,
        "demo": cmd_demo,
    }
    try:
        return handlers[args.command](args)
    except KeyboardInterrupt:
        print("usvnav: interrupted", file=sys.stderr)
        return 130
    except (
        CliError,
        MapError,
        ValueError,
        FileExistsError,
        FileNotFoundError,
        IsADirectoryError,
        NotADirectoryError,
        PermissionError,
    ) as exc:
        if os.environ.get("USVNAV_DEBUG"):
            raise
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"usvnav: error: {msg}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
