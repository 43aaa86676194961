"""The lookahead of ``usvnav plan rl`` (the rollout algorithm over a generalist policy) by horizon, on the harbour
bench's mission sets, and a figure of two Falmouth missions the policy alone loses.

Usage::

    python benchmarks/generalist_lookahead.py [--policy RUN] [--horizons 0,10,30,60] [--sets 0,1,2]
        [--table docs/results/generalist_lookahead.md] [--figure docs/figures/generalist-lookahead-falmouth.png]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from usvnav.evaluation.metrics import path_metrics
from usvnav.evaluation.plots import plot_trajectory_grid
from usvnav.experiments.bench import mission_set_with_geodesics, suite_maps
from usvnav.machine import measured_on
from usvnav.maps import load_map
from usvnav.maps.grid import Scenario
from usvnav.planners.rl import plan_missions, plan_rl_json
from usvnav.stats import wilson_interval
from usvnav.training.runs import load_generalist

FALMOUTH = (
    Scenario((263.3692863060944, 134.09329210875143, 1.7524579058067822), (462.5, 254.5), 10.0),
    Scenario((467.7059590429869, 242.26173329362865, 2.577764165847384), (288.5, 297.5), 10.0),
)
"""Two Falmouth missions of the harbour bench (mission set 0) that the shipped policy loses: bow into a creek and
up an inlet, away from the geodesic round the island."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, default=None, help="generalist run (default: the shipped policy)")
    ap.add_argument("--horizons", default="0,10,30,60", help="'' for the figure alone")
    ap.add_argument("--sets", default="0,1,2", help="harbour bench mission sets (seeds), 200 missions each")
    ap.add_argument("--table", type=Path, default=None)
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args()
    agent = load_generalist(args.policy)
    cfg = agent.config
    maps = suite_maps("harbours")
    sets = [int(s) for s in args.sets.split(",")]
    lines = [
        f"# The lookahead by horizon: harbour bench, mission sets {args.sets} ({200 * len(sets)} missions)",
        "",
        measured_on(),
        "",
        "| horizon (steps) | arrived | 95% interval | collided | timed out | median path / geodesic | "
        "decision time per vessel-step | wall time |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for h in (int(v) for v in args.horizons.split(",") if v):
        ok, crash, ratios, decide, steps, t0 = 0, 0, [], 0.0, 0, time.perf_counter()
        for s in sets:
            for k, sm in enumerate(maps):
                scs, geo = mission_set_with_geodesics(sm.grid, 40, s * 1000 + k, sm.speed)
                ro, _ = plan_missions(agent, cfg, sm.grid, scs, sm.speed, h)
                ok, crash = ok + int(ro.success.sum()), crash + int(ro.collision.sum())
                decide, steps = decide + ro.decision_s, steps + int(ro.steps.max()) * len(scs)
                for i in np.flatnonzero(ro.success):
                    ratios.append(path_metrics(sm.grid, ro.paths[: ro.steps[i] + 1, i])["path_length_px"] / geo[i])
        n = 200 * len(sets)
        low, high = wilson_interval(ok, n)
        lines.append(
            f"| {h} | {ok / n:.1%} | {low:.1%}-{high:.1%} | {crash / n:.1%} | {(n - ok - crash) / n:.1%} | "
            f"{np.median(ratios):.3f} | {decide / steps * 1e6:,.0f} us | {time.perf_counter() - t0:.0f} s |"
        )
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    if args.table and args.horizons:
        args.table.write_text(text)
    if args.figure:
        grid = load_map("falmouth")
        panels = []
        for i, mission in enumerate(FALMOUTH):
            for h, label in ((0, "policy alone"), (30, "lookahead 30 steps")):
                r = plan_rl_json(agent, cfg, grid, mission, "falmouth", 20.0, h)
                panels.append((grid, r, f"Falmouth {i + 1}, {label}"))
        plot_trajectory_grid(panels, args.figure, ncols=2)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
