"""A sweep on a local Ray against the same trainings run one after another in one process: wall time, and every
trial's numbers compared bit for bit (weights, eval JSON, the metrics rows but their wall-clock column).

Usage::

    python benchmarks/sweep_overhead.py [--scenarios fig10a,fig10b,fig10c,fig10d] [--seeds 0-9] [--out DIR]
"""

from __future__ import annotations

import argparse
import csv
import shutil
import time
from pathlib import Path

from usvnav.experiments.runner import train_or_resume
from usvnav.experiments.sweep import SweepConfig, parse_seeds, sweep
from usvnav.machine import cpu_model


def metrics_rows(run: Path) -> list[list[str]]:
    with (run / "metrics.csv").open() as f:
        return [row[:-1] for row in csv.reader(f)]  # all but wall_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="fig10a,fig10b,fig10c,fig10d")
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--out", type=Path, default=Path("sweep-overhead"))
    args = ap.parse_args()
    if args.out.exists():
        shutil.rmtree(args.out)
    config = SweepConfig(tuple(args.scenarios.split(",")), parse_seeds(args.seeds))
    trials = config.trials()
    t0 = time.perf_counter()
    for t in trials:
        train_or_resume(t.config(), args.out / "serial" / t.path)
    serial_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    sweep(config, args.out / "sweep", progress=False)
    sweep_s = time.perf_counter() - t0
    same = 0
    for t in trials:
        a, b = args.out / "serial" / t.path, args.out / "sweep" / "trials" / t.path
        identical = all((a / f).read_bytes() == (b / f).read_bytes() for f in ("policy.safetensors", "eval.json"))
        identical &= metrics_rows(a) == metrics_rows(b)
        same += identical
        if not identical:
            print(f"DIFFERENT: {t.scenario} seed {t.seed}")
    print(
        f"{len(trials)} trainings: one after another {serial_s:.1f} s, as a sweep on a local Ray {sweep_s:.1f} s "
        f"(ratio {sweep_s / serial_s:.2f}, Ray's start included, {cpu_model()}); bit-identical {same} of {len(trials)}"
    )


if __name__ == "__main__":
    main()
