"""Train the paper's single-USV scenarios from scratch and tabulate time-to-solve (README table).

Each (scenario, seed) runs ``usvnav.training.loop.train`` with the default budget, then the greedy evaluation of
``usvnav eval``. Runs go two at a time (one per core; each run is single-threaded). Usage::

    python benchmarks/scenarios.py                       # Fig. 10 a-d, seed 0
    python benchmarks/scenarios.py --seeds 0,1,2 --set lr=0.01 --set target_update=500
"""

from __future__ import annotations

import argparse
import ast
import json
import statistics
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from usvnav.experiments.scenarios import SCENARIOS
from usvnav.machine import cpu_model


def run_one(job: tuple[str, int, dict[str, Any], str]) -> dict[str, Any]:
    from usvnav.evaluation.evaluate import evaluate_run
    from usvnav.experiments.scenarios import scenario_config
    from usvnav.training.loop import train

    name, seed, overrides, root = job
    sc = SCENARIOS[name]
    cfg = scenario_config(name, overrides.pop("preset", None), seed=seed, **overrides)
    out = Path(root) / f"{name}-seed{seed}"
    summary = train(cfg, out, progress=False)
    result, _ = evaluate_run(out)
    m = result["metrics"]
    formation = {
        "in_shape": m.get("fraction_steps_all_pairs_in_range"),
        "min_vessel_px": m.get("min_inter_vessel_distance_px"),
        "mode": sc.mode,
        "eval_solved": m["solved"],
    }
    return {
        **formation,
        "scenario": name,
        "figure": sc.figure,
        "map": sc.map,
        "speed": sc.speed,
        "seed": seed,
        "solved": summary.solved,
        "wall_s": summary.wall_s,
        "env_steps": summary.env_steps,
        "episodes": summary.episodes,
        "env_steps_per_s": summary.env_steps_per_s,
        "eval_success": result["success"],
        "eval_collision": result["collision"],
        "steps": result["steps"],
        "path_px": result["metrics"]["path_length_px"],
        "clearance_px": result["metrics"]["min_clearance_px"],
        "metres_per_px": result["metres_per_px"],
        "narrows": m.get("narrows"),
        "reform": m.get("reform"),
        "turns_deg": m["heading_change_sum_deg"],
        "cpu": cpu_model(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="fig10a,fig10b,fig10c,fig10d")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--set", action="append", default=[], help="override, e.g. lr=0.01 or hidden=(32,32)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", help="keep the run directories here (default: a temporary folder)")
    ap.add_argument("--json", help="also write the rows as JSON")
    args = ap.parse_args()
    overrides = {}
    for item in args.set:
        k, v = item.split("=", 1)
        try:
            overrides[k] = ast.literal_eval(v)
        except (ValueError, SyntaxError):
            overrides[k] = v
    root = args.out or tempfile.mkdtemp(prefix="usvnav-scenarios-")
    jobs = [(s, int(seed), dict(overrides), root) for s in args.scenarios.split(",") for seed in args.seeds.split(",")]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(run_one, jobs))
    print(f"overrides: {overrides or 'none (defaults)'}; times measured on {cpu_model()}")
    print(
        "| scenario | map | mode | px/step | seed | solved | greedy eval | wall s | env steps | episodes | "
        "leader path px | min clearance px | m/px | steps in shape | min vessel gap px |"
    )
    print("|---|---|---|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        ev = "success" if r["eval_success"] else ("collision" if r["eval_collision"] else "no arrival")
        shape = "-" if r["in_shape"] is None else f"{r['in_shape']:.0%}"
        gap = "-" if r["min_vessel_px"] is None else f"{r['min_vessel_px']:.0f}"
        print(
            f"| {r['figure']} | {r['map']} | {r['mode'] or 'single'} | {r['speed']:g} | {r['seed']} | "
            f"{'yes' if r['solved'] else 'no'} | {ev} | {r['wall_s']:.1f} | {r['env_steps']:,} | "
            f"{r['episodes']:,} | {r['path_px']:.0f} | {r['clearance_px']:.1f} | {r['metres_per_px']:.1f} | "
            f"{shape} | {gap} |"
        )
    narrows = [r for r in rows if r["narrows"] and r["narrows"]["steps_inside"]]
    if narrows:
        print("\npair distances (px, min-max) where the water across the leader's track is narrower than D3 max:")
        print("| scenario | seed | steps inside | inside: L-f1, L-f2, f1-f2 | outside: L-f1, L-f2, f1-f2 |")
        print("|---|---:|---:|---|---|")
        for r in narrows:
            nr = r["narrows"]

            def spans(d: dict[str, Any]) -> str:
                return ", ".join("-" if v is None else f"{v[0]:.0f}-{v[1]:.0f}" for v in d.values())

            print(
                f"| {r['figure']} | {r['seed']} | {nr['steps_inside']} | {spans(nr['pair_min_max_inside_px'])} | "
                f"{spans(nr['pair_min_max_outside_px'])} |"
            )
    reform = [r for r in rows if r["reform"]]
    if reform:
        print("\nre-forming (flexible rule: arrives in shape, every deformation back in range within 5 steps of its")
        print("cause, no pair over 2 x D3 max, in range on >= 80% of the steps outside the narrows):")
        print(
            "| scenario | seed | in shape outside narrows | deformations (cause: steps to re-form) | "
            "arrives in shape | widest pair px | leader turns deg |"
        )
        print("|---|---:|---:|---|---|---:|---:|")
        for r in reform:
            f = r["reform"]
            out = f["fraction_in_shape_outside_narrows"]
            events = ", ".join(f"{e['cause']}: {e['steps_to_reform']}" for e in f["deformations"]) or "none"
            print(
                f"| {r['figure']} | {r['seed']} | {'-' if out is None else f'{out:.0%}'} | {events} | "
                f"{'yes' if f['arrives_in_shape'] else 'no'} | {f['max_pair_distance_px']:.0f} | {r['turns_deg']:.0f} |"
            )
    by_scenario: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_scenario.setdefault(r["figure"], []).append(r)
    print("\n| scenario | seeds solved (3 in a row) | greedy evaluations solving | median wall s | wall s range |")
    print("|---|---:|---:|---:|---|")
    for fig, rs in by_scenario.items():
        walls = sorted(r["wall_s"] for r in rs)
        median = statistics.median(walls)
        print(
            f"| {fig} | {sum(r['solved'] for r in rs)}/{len(rs)} | {sum(r['eval_solved'] for r in rs)}/{len(rs)} | "
            f"{median:.0f} | {walls[0]:.0f}-{walls[-1]:.0f} |"
        )
    n_ok = sum(r["eval_solved"] for r in rows)
    print(
        f"\n{n_ok}/{len(rows)} greedy evaluations solve the task (goal reached collision-free; a fixed "
        "formation also in shape on at least 90% of steps, a flexible one re-forming as above)"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
