"""The commands that read a run directory: ``usvnav eval``, ``usvnav plot`` and ``usvnav export``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from usvnav.cli.common import SUMMARIES, CliError, add_sea_flags, check_outputs, positive_float, positive_int


def add_eval_parser(sub: Any) -> None:
    e = sub.add_parser("eval", help=SUMMARIES["eval"])
    e.add_argument("run", type=Path, help="run directory (from usvnav train)")
    e.add_argument("--json", type=Path, help="write the rollout JSON here (default RUN/eval.json)")
    e.add_argument("--plot", type=Path, help="write the trajectory figure here (default RUN/trajectory.png)")
    add_sea_flags(e, "evaluate in another sea than the run's (a run trained in calm water has no input for a current)",
                  vessel_default=None, shown="the run's")  # fmt: skip


def add_plot_parser(sub: Any) -> None:
    pl = sub.add_parser("plot", help=SUMMARIES["plot"])
    pl.add_argument("run", type=Path, help="run directory (from usvnav train)")
    pl.add_argument("--window", type=positive_int, default=1000, help="moving-average window (episodes)")


def add_export_parser(sub: Any) -> None:
    ex = sub.add_parser("export", help=SUMMARIES["export"])
    ex.add_argument("run", type=Path, help="run directory (from usvnav train) or plan JSON (usvnav plan --json)")
    ex.add_argument("--geojson", type=Path, help="write the route as GeoJSON (lon/lat; georeferenced maps)")
    ex.add_argument("--gpx", type=Path, help="write the route as GPX 1.1 (chart plotters, OpenCPN)")
    ex.add_argument("--waypoints", type=Path, help="ArduPilot / QGroundControl mission (QGC WPL 110)")
    ex.add_argument("--csv", type=Path, help="write the route as CSV (px, and lat/lon and metres where georeferenced)"
                    " with the heading command of every step")  # fmt: skip
    ex.add_argument("--speed-mps", type=positive_float, metavar="M/S",
                    help="the vessel's speed: times in the CSV, a speed command in the mission")  # fmt: skip


def describe(result: dict[str, Any]) -> str:
    """One line of an evaluation: held-out success rates (a generalist), else the rollout's outcome and shape."""
    if "success_rate" in result:
        return (
            f"{result['success_rate']:.1%} of {result['missions']} held-out missions arrive collision-free, "
            f"{result['collision_rate']:.1%} collide, {result['mean_steps']:.1f} steps on average"
        )
    m = result["metrics"]
    outcome = "success" if result["success"] else ("collision" if result["collision"] else "no arrival")
    metres = f" ({m['path_length_m']:.1f} m)" if result.get("metres_per_px", 1.0) != 1.0 else ""
    who = "leader path" if result.get("kind") == "formation" else "path"
    text = (
        f"{outcome} in {result['steps']} steps, {who} {m['path_length_px']:.1f} px{metres}, "
        f"min clearance {m['min_clearance_px']:.1f} px"
    )
    if result.get("kind") == "formation":
        text += _describe_formation(m, result["success"])
    return text


def _describe_formation(m: dict[str, Any], success: bool) -> str:
    text = (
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
    return text + f"; {'solves' if m.get('solved', success) else 'does not solve'} the task"


def run_eval(args: argparse.Namespace) -> int:
    from usvnav.evaluation.evaluate import eval_outputs, write_eval

    sea = {"vessel": args.vessel, "current": args.current, "wind": args.wind}
    if any(sea.values()) and args.json is None:
        raise CliError("evaluating in another sea than the run's: give --json F (RUN/eval.json keeps the run's own)")
    files = eval_outputs(args.run, args.json, args.plot)  # every file the eval writes, and only those
    if "--plot" not in files and args.plot is not None:  # a generalist: judged on its held-out missions
        raise CliError(f"--plot {args.plot}: {args.run} is a generalist run, judged on its held-out missions: it has "
                       "no single trajectory to draw")  # fmt: skip
    if "--plot" in files and any(sea.values()) and args.plot is None:
        args.plot = args.json.with_suffix(".png")
        files = eval_outputs(args.run, args.json, args.plot)
    check_outputs(dict(files), figures=("--plot",))
    result = write_eval(args.run, args.json, args.plot, sea)
    print(describe(result))
    names = [str(f) for f in files.values()]
    print(f"wrote {names[0] if len(names) == 1 else ', '.join(names[:-1]) + ' and ' + names[-1]}")
    solved = result["metrics"]["solved"] if "metrics" in result else result["success_rate"] >= 0.97
    return 0 if solved else 1


def run_plot(args: argparse.Namespace) -> int:
    from usvnav.evaluation.plots import plot_training_curve
    from usvnav.training import runs

    runs.load_config(args.run)
    metrics = args.run / runs.METRICS
    if not metrics.is_file():
        raise CliError(f"{metrics} not found")
    outputs = {"the training curve": args.run / "training_curve.png"}
    if (args.run / runs.POLICY).is_file():  # and the eval's files: every one checked before anything is written
        from usvnav.evaluation.evaluate import eval_outputs

        outputs.update(eval_outputs(args.run))
    check_outputs(outputs)
    plot_training_curve(metrics, args.run / "training_curve.png", window=args.window)
    print(f"wrote {args.run / 'training_curve.png'}")
    if (args.run / runs.POLICY).is_file():
        run_eval(argparse.Namespace(run=args.run, json=None, plot=None, vessel=None, current=None, wind=None))
    return 0


def run_export(args: argparse.Namespace) -> int:
    from usvnav.evaluation.evaluate import evaluate_run
    from usvnav.evaluation.export import export

    if not (args.geojson or args.waypoints or args.csv or args.gpx):
        raise CliError("nothing to export: give --geojson, --gpx, --waypoints and/or --csv")
    check_outputs({"--geojson": args.geojson, "--gpx": args.gpx, "--waypoints": args.waypoints, "--csv": args.csv})
    if args.run.is_file():
        result, grid = _plan_file(args.run)
    else:
        result, grid = evaluate_run(args.run)
    if args.speed_mps is not None and not grid.has_scale:
        raise CliError(f"--speed-mps needs a map with a scale in metres; {result['map']!r} has none")
    if (args.waypoints or args.gpx) and not result.get("success", False):
        raise CliError(f"the route of {args.run} does not arrive collision-free: no mission to hand to a vehicle")
    paths = export(result, grid.metres_per_px, args.geojson, args.waypoints, args.csv, args.speed_mps, args.gpx)
    for path in paths:
        print(f"wrote {path}")
    return 0


def _plan_file(path: Path) -> tuple[dict[str, Any], Any]:
    """A plan JSON of ``usvnav plan --json`` and its map (by the name it records)."""
    import json

    from usvnav.maps import load_map
    from usvnav.maps.grid import MapError
    from usvnav.schemas import SchemaError, validate

    def no_constant(name: str) -> None:
        raise ValueError(f"{name} is not a JSON number")

    try:
        result = json.loads(path.read_text(), parse_constant=no_constant)
    except (OSError, UnicodeDecodeError, ValueError) as error:  # JSONDecodeError is a ValueError
        raise CliError(f"{path}: not a plan JSON ({error})") from None
    except RecursionError:
        raise CliError(f"{path}: not a plan JSON (nested too deeply)") from None
    if not isinstance(result, dict) or result.get("kind") != "plan" or not result.get("vessels"):
        raise CliError(f"{path}: not a plan JSON of usvnav plan --json (nor a run directory)")
    try:
        validate("plan", result)
    except SchemaError as error:
        raise CliError(f"{path}: not a plan JSON of usvnav plan --json ({error})") from None
    try:
        return result, load_map(str(result["map"]))
    except MapError as error:
        raise CliError(f"{path}: its map {result['map']!r} cannot be loaded ({error})") from None
