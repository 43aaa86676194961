"""The machine a measurement ran on, for every table that prints a speed: speeds compare only on one CPU."""

from __future__ import annotations

import contextlib
import datetime
import os
import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; elsewhere what :mod:`platform` knows) and how many cores this
    process may use, e.g. ``"AMD EPYC, 2 cores"``."""
    name = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - macOS and Windows have no affinity call
        cores = os.cpu_count() or 1
    return f"{name}, {cores} core{'s' if cores != 1 else ''}"


def measured_on() -> str:
    """One line for a table of speeds: ``"Times measured on AMD EPYC, 2 cores, 2026-12-22."``."""
    return f"Times measured on {cpu_model()}, {datetime.date.today().isoformat()}."
