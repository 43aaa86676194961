"""usvnav SAC beside usvnav DQN on the paper's scenarios (Fig. 10 a-d; the formation's Fig. 12 and 14), over seeds.

Each scenario x seed x learner is trained from scratch with that learner's defaults (``usvnav train single|formation
--scenario S --seed N --algo dqn|sac``; runs already finished in ``--runs`` as ``S-ALGO-seedN`` are reused,
interrupted ones resume) and evaluated greedily from the scenario start. Reported per scenario: arrivals, the
(leader's) path length against the fast-marching geodesic (the FMM baseline's, 2 px margin, as ``usvnav reproduce``
reports it), the heading-change sum, and the training time: for DQN until it stopped solved, for SAC (a fixed
budget) until its first greedy route within ``--ratio`` x the geodesic (single USV) or its first greedy rollout that
solves the task (formation: in shape by the shape rules) and until its whole budget. Formation scenarios add the
shape criteria of the flexible issue: the task solved by the shape rule, steps in shape outside the narrows,
arrival in shape, every deformation re-formed within 5 steps.

Usage::

    python benchmarks/sac_vs_dqn.py --runs runs/sac-vs-dqn --seeds 0,1,2 [--scenarios fig10a,fig10b] [--md F]
    python benchmarks/sac_vs_dqn.py --runs runs/sac-vs-dqn --scenarios fig12a,fig12b,fig14a,fig14b,fig14c
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.machine import measured_on


def _geodesic(map_name: str) -> float:
    from usvnav.maps import load_map
    from usvnav.planners.fmm import fmm_plan

    grid = load_map(map_name)
    return float(fmm_plan(grid, grid.scenario).geodesic_px)


def run_one(runs_dir: Path, scenario: str, seed: int, algo: str, threads: int = 1) -> dict[str, Any]:
    from usvnav.experiments.runner import train_or_resume
    from usvnav.experiments.scenarios import scenario_config

    cfg = scenario_config(scenario, algo=algo, seed=seed, torch_threads=threads)
    run = runs_dir / f"{scenario}-{algo}-seed{seed}"
    result = train_or_resume(cfg, run)
    summary = json.loads((run / "summary.json").read_text())
    return {"scenario": scenario, "seed": seed, "algo": algo, "eval": result, "summary": summary,
            "speed": cfg.env.speed}  # fmt: skip


def row(r: dict[str, Any], geodesic: float, ratio: float) -> dict[str, Any]:
    m, s = r["eval"]["metrics"], r["summary"]
    if "reform" in m:  # the formation: the first evaluation that solves by the shape rules
        within = [e for e in s["evals"] if e.get("solves")]
    else:
        within = [e for e in s["evals"] if e["success"] and e["steps"] * r["speed"] <= ratio * geodesic + 1e-6]
    shape = m.get("reform") or {}
    out = {
        "solves": bool(m.get("solved")),
        "in_shape_outside": shape.get("fraction_in_shape_outside_narrows"),
        "arrives_in_shape": shape.get("arrives_in_shape"),
        "re_formed": shape.get("re_formed"),
        "arrived": bool(r["eval"]["success"]) and not r["eval"]["collision"],
        "ratio": m["path_length_px"] / geodesic,
        "turns": m["heading_change_sum_deg"],
        "clearance": m["min_clearance_px"],
        "wall": s["wall_s"],
        "solved_wall": s["evals"][-1]["wall_s"] if s["solved"] and r["algo"] == "dqn" else None,
        "within_wall": within[0]["wall_s"] if within else None,
    }
    if s.get("members"):  # a population's route exists once all its members trained and the best was kept
        final = out["arrived"] and m["path_length_px"] <= ratio * geodesic + 1e-6
        out["within_wall"] = s["wall_s"] if final or (out["solves"] and "reform" in m) else None
    return out


def _med(values: list[float | None]) -> str:
    v = [x for x in values if x is not None]
    if not v:
        return "-"
    return f"{np.median(v):.3g} ({min(v):.3g}-{max(v):.3g})" if len(v) > 1 else f"{v[0]:.3g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, required=True, help="folder of the runs (reused and resumed)")
    ap.add_argument("--scenarios", default="fig10a,fig10b,fig10c,fig10d")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--ratio", type=float, default=1.15, help="path length bound (x geodesic) of SAC's timing")
    ap.add_argument("--md", type=Path, help="write the table here (Markdown)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per run (1: two runs share 2 cores)")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    single_head = (
        "| scenario | learner | arrived | path / geodesic | heading-change sum deg | min clearance px | training s "
        "(solved, or first route within the bound) | training s (all) |\n|---|---|---:|---:|---:|---:|---:|---:|"
    )
    formation_head = (
        "| scenario | learner | arrived | solves (shape rules) | in shape outside narrows | arrives in shape | "
        "re-formed | leader path / geodesic | heading-change sum deg | min clearance px | training s (solved, or "
        "first solving rollout) | training s (all) |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    lines = [
        f"seeds {seeds}; median (min-max) over seeds; path / geodesic of the FMM baseline; SAC timed to its first "
        f"greedy route within {args.ratio:g} x the geodesic (formation: its first greedy rollout that solves)",
        "",
        measured_on(),
        "",
    ]
    head = None
    for scenario in args.scenarios.split(","):
        from usvnav.experiments.scenarios import SCENARIOS, scenario_config

        formation = SCENARIOS[scenario].kind == "formation"
        if head != (formation_head if formation else single_head):
            head = formation_head if formation else single_head
            lines += ["", head]
        geodesic = _geodesic(scenario_config(scenario).map)
        for algo in ("dqn", "sac"):
            rows = [row(run_one(args.runs, scenario, seed, algo, args.threads), geodesic, args.ratio) for seed in seeds]
            timed = [r["solved_wall"] if algo == "dqn" else r["within_wall"] for r in rows]
            print(json.dumps({"scenario": scenario, "algo": algo, "rows": rows}), flush=True)
            cells = [scenario, algo, f"{sum(r['arrived'] for r in rows)}/{len(rows)}"]
            if formation:
                cells += [
                    f"{sum(r['solves'] for r in rows)}/{len(rows)}",
                    _med([r["in_shape_outside"] for r in rows]),
                    f"{sum(bool(r['arrives_in_shape']) and r['arrived'] for r in rows)}/{len(rows)}",
                    f"{sum(bool(r['re_formed']) and r['arrived'] for r in rows)}/{len(rows)}",
                ]
            cells += [
                _med([r["ratio"] for r in rows]),
                _med([r["turns"] for r in rows]),
                _med([r["clearance"] for r in rows]),
                f"{_med(timed)} ({sum(t is not None for t in timed)}/{len(rows)})",
                _med([r["wall"] for r in rows]),
            ]
            lines.append("| " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    print("\n" + text)
    if args.md:
        args.md.write_text(text)


if __name__ == "__main__":
    main()
