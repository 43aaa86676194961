"""Generalists trained from scratch on several seeds, each benched on the same fixed mission sets: the spread of
what ``usvnav train generalist`` gives, not one lucky run.

Train the runs first (``usvnav train generalist --out runs/gen-s0 --seed 0``, likewise seeds 1 and 2), then::

    python benchmarks/generalist_seeds.py runs/gen-s0 runs/gen-s1 runs/gen-s2 [--out DIR] [--suites generated,harbours]

Per run: its training time and env steps (``summary.json``), and per suite the arrival rate, the collisions and the
median path over the geodesic (``usvnav bench SUITE --n N --methods rl --policy RUN``, the suite's default size);
then across runs the mean, the standard deviation and the range. Writes ``DIR/SEEDS.md`` and ``DIR/seeds.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from usvnav.experiments.bench import bench
from usvnav.io import atomic_write_json
from usvnav.machine import cpu_model

SUITE_N = {"generated": 1000, "paper": 500, "harbours": 200}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=Path("seeds-bench"))
    ap.add_argument("--suites", default="generated,harbours")
    ap.add_argument("--seed", type=int, default=0, help="mission-set seed of the bench")
    args = ap.parse_args()
    suites = [s for s in args.suites.split(",") if s]
    rows = []
    for run in args.runs:
        summary = json.loads((run / "summary.json").read_text())
        config = json.loads((run / "config.json").read_text())
        row = {"run": str(run), "seed": config.get("seed"), "wall_s": summary.get("wall_s"),
               "env_steps": summary.get("env_steps"), "cpu": summary.get("cpu") or "CPU not recorded"}  # fmt: skip
        for suite in suites:
            s = bench(
                suite, SUITE_N[suite], ["rl"], run, args.out / run.name / suite, seed=args.seed, log=lambda m: None
            )
            row[suite] = {k: s["rl"][k] for k in ("success", "collision", "median_ratio")}
            print(f"{run}: {suite} arrived {s['rl']['success']:.1%}, median ratio {s['rl']['median_ratio']:.3f}")
        rows.append(row)
    command = f"python benchmarks/generalist_seeds.py {' '.join(map(str, args.runs))}"
    header = " | ".join(f"{s} arrived | {s} path/geodesic" for s in suites)
    lines = ["# Generalists from scratch, one per training seed", "",
             f"Bench mission sets of seed {args.seed}; `{command}`.", "",
             f"Benched on {cpu_model()}; each training time on the CPU its run's `summary.json` names.",
             "",
             f"| run | seed | training | trained on | env steps | {header} |",
             "|---|---:|---:|---|---:|" + "---:|---:|" * len(suites)]  # fmt: skip
    for r in rows:
        cells = " | ".join(f"{r[s]['success']:.1%} | {r[s]['median_ratio']:.3f}" for s in suites)
        lines.append(f"| {r['run']} | {r['seed']} | {r['wall_s'] / 60:.1f} min | {r['cpu']} | {r['env_steps']:,} | "
                     f"{cells} |")  # fmt: skip
    stats = {}
    for s in suites:
        for key in ("success", "median_ratio"):
            v = np.array([r[s][key] for r in rows])
            stats[f"{s}.{key}"] = {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
                                   "min": float(v.min()), "max": float(v.max())}  # fmt: skip
    wall = np.array([r["wall_s"] for r in rows]) / 60
    sd = wall.std(ddof=1) if wall.size > 1 else 0.0
    lines += ["", f"Across {len(rows)} runs (mean, sd, range): training {wall.mean():.1f} min, sd {sd:.1f}, "
              f"{wall.min():.1f}-{wall.max():.1f}"]  # fmt: skip
    for name, st in stats.items():
        fmt = ".1%" if name.endswith("success") else ".3f"
        lines.append(f"- {name}: {st['mean']:{fmt}}, sd {st['sd']:{fmt}}, {st['min']:{fmt}}-{st['max']:{fmt}}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "SEEDS.md").write_text("\n".join(lines) + "\n")
    atomic_write_json(args.out / "seeds.json", {"runs": rows, "stats": stats})
    print("\n".join(lines))


if __name__ == "__main__":
    main()
