"""``usvnav demo``: the paper's default scenario and a formation trained from scratch, harbour missions planned by
the shipped generalist, and Portsmouth's time-optimal routes at ebb and flood, as figures (``make demo``)."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path
from typing import Any

from usvnav.cli.common import SUMMARIES, seed

DEMO_MISSIONS = (("portsmouth", 20.0), ("poole", 20.0), ("plymouth", 20.0), ("complex", 50.0), ("simple", 30.0))
"""The demo's missions for the shipped generalist: each map's own, at its step (px; metres on a harbour's
scale)."""


def add_parser(sub: Any) -> None:
    d = sub.add_parser("demo", help=SUMMARIES["demo"])
    d.add_argument(
        "--out", type=Path, default=Path("demo-out"), help="folder for the demo's figures (default demo-out)"
    )
    d.add_argument("--seed", type=seed, default=0, help="seed (default 0)")


def run(args: argparse.Namespace) -> int:
    import usvnav.api as api
    from usvnav.cli.train import print_trained
    from usvnav.evaluation.plots import plot_map
    from usvnav.maps import NAMED_MAPS, named_map
    from usvnav.training.runs import POLICY, SHIPPED_GENERALIST

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    for name in NAMED_MAPS:
        plot_map(named_map(name), out / f"map-{name}.png")
    run_dir, frun = out / f"fig10d-seed{args.seed}", out / f"fig14a-seed{args.seed}"
    for r in (run_dir, frun):
        if (r / "config.json").exists():
            shutil.rmtree(r)  # the demo's own output, recreated each time
    print("training a single USV on the complex map at 50 px/step (paper Fig. 10d) from scratch ...")
    print_trained(api.train("single", run_dir, scenario="fig10d", seed=args.seed, progress=True))
    print("training a flexible three-USV formation on the simple map (paper Fig. 14a) from scratch ...")
    print_trained(api.train("formation", frun, scenario="fig14a", seed=args.seed, progress=True))
    if (SHIPPED_GENERALIST / POLICY).is_file():
        # After the trainings: the ray caster's and torch's thread pools would slow the numpy learner down.
        print("planning harbour and paper missions with the shipped generalist policy (no training) ...")
        policy = api.load_policy()
        for name, step in DEMO_MISSIONS:
            grid = api.load_map(name)
            scaled = grid.has_scale
            route = api.plan(grid, policy=policy, leg_m=step * grid.metres_per_px if scaled else None,
                             speed=None if scaled else step)  # fmt: skip
            route.to_json(out / f"plan-{name}.json")
            route.plot(out / f"plan-{name}.png", title=f"{name}: shipped generalist")
            print(f"  {route.summary()}")
    print("planning Portsmouth's mission for an Otter USV at peak ebb and peak flood (time-optimal) ...")
    for phase in ("ebb", "flood"):
        route = api.plan("portsmouth", method="time-optimal", current=f"tidal:2.5,{phase}", vessel="otter")
        route.to_json(out / f"plan-portsmouth-{phase}.json")
        route.plot(out / f"plan-portsmouth-{phase}.png", title="portsmouth: time-optimal")
        print(route.summary())
    print(
        f"figures: {out}/plan-*.png, {run_dir}/trajectory.png, {run_dir}/training_curve.png, {frun}/trajectory.png, "
        f"{frun}/pair_distances.png, {out}/map-*.png"
    )
    return 0
