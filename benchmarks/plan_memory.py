"""The peak memory of ``usvnav plan`` by method and map size beside the estimate it is refused by
(:mod:`usvnav.planners.memory`): the estimate must lie above every measured peak, and not far above.

Each plan runs in its own process (peak resident set size from ``resource.getrusage`` of the child); the maps are
open water with two islands and a diagonal mission, with the default margin (2 px) and without one.

    python benchmarks/plan_memory.py [--sides 500 1000] [--methods fmm astar apf rl time-optimal]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from usvnav.planners.memory import plan_memory_estimate


def peak_rss_bytes(argv: list[str]) -> tuple[int, int]:
    """(exit status, the child's peak resident bytes) of one command, run alone."""
    code = (
        "import resource, subprocess, sys; r = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL,"
        " stderr=subprocess.DEVNULL); print(r.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
    )
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, check=True).stdout
    rc, kb = out.split()
    return int(rc), int(kb) * 1024


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sides", type=int, nargs="+", default=[500, 1000])
    ap.add_argument("--methods", nargs="+", default=["fmm", "astar", "apf", "rl", "time-optimal"])
    args = ap.parse_args()
    print(f"{'method':13s} {'side':>6s} {'margin':>6s} {'peak GB':>8s} {'estimate GB':>11s} {'ratio':>6s}")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for side in args.sides:
            occ = np.zeros((side, side), bool)
            occ[side // 4 : side // 3, side // 5 : 3 * side // 4] = True
            occ[side // 2 : 3 * side // 5, side // 4 : 4 * side // 5] = True
            path = Path(tmp) / f"m{side}.npy"
            np.save(path, occ)
            s, g = str(side // 40), str(side - side // 40)
            for method in args.methods:
                for margin in (True, False):
                    argv = [sys.executable, "-m", "usvnav.cli", "plan", method, "--map", str(path), "--start", s, s,
                            "45", "--goal", g, g, *([] if margin else ["--clearance-px", "0"])]  # fmt: skip
                    rc, peak = peak_rss_bytes(argv)
                    est = sum(plan_memory_estimate(side, side, method, margin).values())
                    worst = max(worst, peak / est)
                    print(f"{method:13s} {side:6d} {margin!s:>6s} {peak / 1e9:8.3f} {est / 1e9:11.3f} "
                          f"{est / peak:6.2f}" + ("" if rc in (0, 1) else f"  (exit {rc})"))  # fmt: skip
    print(f"largest peak / estimate: {worst:.2f} (must stay below 1)")
    return 0 if worst < 1 else 1


if __name__ == "__main__":
    raise SystemExit(main())
