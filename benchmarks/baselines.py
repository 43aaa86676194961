"""RL policies beside the classical planners on the Fig. 10 scenarios (README table).

For each scenario: the fast-marching path and the 8-connected grid path (``usvnav.planners``), and, when
``--runs DIR`` holds trained runs named ``<scenario>-seed0`` (as ``benchmarks/scenarios.py --out DIR`` writes
them), the greedy RL path and its per-decision latency (one forward pass) against replanning from scratch::

    python benchmarks/scenarios.py --out runs/fig10 && python benchmarks/baselines.py --runs runs/fig10
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from usvnav.experiments.reproduce import decision_latency_s
from usvnav.experiments.scenarios import SCENARIOS
from usvnav.machine import measured_on
from usvnav.maps import named_map
from usvnav.planners.astar import grid_plan
from usvnav.planners.common import plan_json
from usvnav.planners.fmm import fmm_plan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="fig10a,fig10b,fig10c,fig10d")
    ap.add_argument("--runs", type=Path, help="folder with trained runs <scenario>-seed0")
    args = ap.parse_args()
    print(measured_on() + "\n")
    print(
        "| scenario | method | success | path px | x geodesic | min clearance px | turns over 60 deg | "
        "heading change sum deg | planning / decision |"
    )
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    for name in args.scenarios.split(","):
        sc = SCENARIOS[name]
        grid = named_map(sc.map)
        rows = []
        geodesic = None
        for method, planner in (("fast marching", fmm_plan), ("grid 8-connected", grid_plan)):
            r = plan_json(grid, grid.scenario, planner(grid, grid.scenario), sc.map, sc.speed)
            m = r["metrics"]
            geodesic = m["geodesic_px"]
            rows.append(
                (
                    method,
                    r["success"],
                    m["path_length_px"],
                    m["ratio_to_geodesic"],
                    m["min_clearance_px"],
                    m["infeasible_turns"],
                    m["heading_change_sum_deg"],
                    f"{m['planning_s'] * 1000:.0f} ms",
                )
            )
        if args.runs and (args.runs / f"{name}-seed0" / "eval.json").is_file():
            run = args.runs / f"{name}-seed0"
            ev = json.loads((run / "eval.json").read_text())
            m = ev["metrics"]
            rows.append(
                (
                    "DQN (usvnav)",
                    ev["success"],
                    m["path_length_px"],
                    m["path_length_px"] / geodesic,
                    m["min_clearance_px"],
                    0,
                    m["heading_change_sum_deg"],
                    f"{decision_latency_s(run) * 1e6:.0f} us",
                )
            )
        for method, ok, length, ratio, clear, turns, turn_sum, t in rows:
            print(
                f"| {sc.figure} | {method} | {'yes' if ok else 'no'} | {length:.0f} | {ratio:.3f} | {clear:.1f} | "
                f"{turns} | {turn_sum:.0f} | {t} |"
            )


if __name__ == "__main__":
    main()
