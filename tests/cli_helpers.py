"""Running the command line from the tests: as a subprocess, and the one-line-error check."""

from __future__ import annotations

import subprocess
import sys


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "usvnav.cli", *args], capture_output=True, text=True, timeout=300)


def one_line(r: subprocess.CompletedProcess[str]) -> str:
    """The single line of a user error (exit 2, no traceback)."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]
