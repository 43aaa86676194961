"""Start-up of whole processes: ``import usvnav``, ``usvnav --help`` and one planned mission, median of N runs.

The baseline in the same run is the bare interpreter (``python -c pass``): each command's time is given in
seconds and over it. The targets of issue 37 (an idle machine): ``import usvnav`` <= 0.3 s, ``usvnav --help``
<= 0.5 s, ``usvnav plan rl --map poole --lookahead 0`` <= 2.5 s wall.

    python benchmarks/startup.py [--runs 5] [--out docs/results/startup.txt]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from usvnav.machine import cpu_model

PY = sys.executable
USVNAV = [PY, "-m", "usvnav.cli"]
COMMANDS = {
    "python -c pass (baseline)": ([PY, "-c", "pass"], None),
    "import usvnav": ([PY, "-c", "import usvnav"], 0.3),
    "usvnav --help": ([*USVNAV, "--help"], 0.5),
    "usvnav plan --help": ([*USVNAV, "plan", "--help"], 0.5),
    "usvnav plan rl --map poole --lookahead 0": ([*USVNAV, "plan", "rl", "--map", "poole", "--lookahead", "0"], 2.5),
    "usvnav plan fmm --map poole": ([*USVNAV, "plan", "fmm", "--map", "poole"], None),
    "import usvnav; gym.make('usvnav/SingleUSV-v0')": (
        [PY, "-c", "import gymnasium as gym, usvnav; gym.make('usvnav/SingleUSV-v0')"],
        None,
    ),
}
"""Label -> (argv, the target in seconds or None)."""


def wall(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=os.environ.copy())
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    for argv, _ in COMMANDS.values():  # warm the file cache and numba's on-disk cache once
        wall(argv)
    rows = []
    base = None
    for label, (argv, target) in COMMANDS.items():
        times = sorted(wall(argv) for _ in range(args.runs))
        med = statistics.median(times)
        base = base or med
        verdict = "" if target is None else ("holds" if med <= target else "OVER")
        rows.append(
            f"| {label} | {med:.2f} | {times[0]:.2f}-{times[-1]:.2f} | {med / base:.1f} x | "
            f"{'' if target is None else f'{target:g}'} | {verdict} |"
        )
    text = "\n".join(
        [
            f"Whole-process wall time, median of {args.runs} ({cpu_model()}, Python {sys.version.split()[0]})",
            "",
            "| command | median s | range s | over the bare interpreter | target s | |",
            "|---|---|---|---|---|---|",
            *rows,
        ]
    )
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
