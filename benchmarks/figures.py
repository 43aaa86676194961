"""Side-by-side trajectory figures of trained runs (the README's fixed-vs-flexible and harbour panels).

    python benchmarks/figures.py RUN [RUN ...] --out fig.png [--cols 4] [--titles "Fig. 12(a)" ...]

Each RUN is evaluated greedily (as ``usvnav eval``) and drawn in one panel, row by row.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from usvnav.evaluation.evaluate import evaluate_run
from usvnav.evaluation.plots import plot_trajectory_grid


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--cols", type=int, default=4)
    ap.add_argument("--titles", nargs="*", help="one panel title per run (default: the run folder's name)")
    args = ap.parse_args()
    titles = args.titles or [r.name for r in args.runs]
    if len(titles) != len(args.runs):
        ap.error("give one title per run")
    panels = []
    for run, title in zip(args.runs, titles):
        result, grid = evaluate_run(run)
        panels.append((grid, result, title))
    plot_trajectory_grid(panels, args.out, args.cols)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
