"""The exhaustive hostile-input run: ``tests/test_hostile.py`` with many more fuzz examples per reader (CI runs 40),
plus the write-fault injection of ``tests/test_write_errors.py``; prints the cases, the failures and the time.

    python benchmarks/hostile.py [--examples 2000] [--out docs/results/hostile.txt]

Every case is bounded in time (pytest-timeout, 120 s a case): a hang is a failure, not a stuck run.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from usvnav.machine import cpu_model

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", type=int, default=2000, help="fuzz examples per reader (default 2000)")
    ap.add_argument("--out", type=Path, help="also write the report here")
    args = ap.parse_args()
    env = {**os.environ, "USVNAV_HOSTILE_EXAMPLES": str(args.examples), "MPLBACKEND": "Agg"}
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "-p", "no:cacheprovider",
                        "tests/test_hostile.py", "tests/test_write_errors.py"],
                       cwd=ROOT, env=env, capture_output=True, text=True)  # fmt: skip
    wall = time.perf_counter() - t0
    tail = [ln for ln in r.stdout.splitlines() if re.search(r"passed|failed|error", ln)]
    lines = [
        f"hostile inputs, {args.examples} fuzz examples per reader: {tail[-1] if tail else r.stdout[-200:]}",
        f"wall {wall:.0f} s on {cpu_model()}",
        *[ln for ln in r.stdout.splitlines() if ln.startswith("FAILED")],
    ]
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if args.out:
        args.out.write_text(text)
    return r.returncode


if __name__ == "__main__":
    raise SystemExit(main())
