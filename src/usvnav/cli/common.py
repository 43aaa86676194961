"""What every command shares: the parser class whose errors are one line, the number types of the options, the
user-facing error, and the sea options (current, wind, vessel) defined once."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, NoReturn

from usvnav.validate import MAX_STEP_PX as MAX_SIDE

EXIT_USAGE = 2
EXIT_DIVERGED = 3
"""`usvnav train` stopped because the loss or the weights became non-finite (the last checkpoint is intact)."""
VESSEL_CHOICES = ("paper", "otter")
"""The vessel models (:data:`usvnav.sea.vessel.VESSELS`), listed here so that parsing imports no physics."""
CURRENT_SPECS = "uniform:SPEED,DIR, vortices:N,SEED[,EDGE], tidal:PEAK,flood|ebb|HOURS, file:PATH"
"""The forms of a current (:func:`usvnav.sea.currents.parse_current`), for the help of every ``--current``."""

SUMMARIES = {
    "train": "train a policy (DQN or SAC) and write a run directory",
    "eval": "greedy rollout of a trained run from its scenario start",
    "plot": "training curve and trajectory figures of a run",
    "maps": "list, show and export maps",
    "export": "georeferenced paths of a run: GeoJSON, QGC WPL 110 mission, CSV",
    "plan": "plan one mission: a trained generalist (rl), fast marching, A*, APF or the time-optimal planner",
    "bench": "a fixed-seed mission suite on unseen maps, every method on the same missions",
    "sweep": "scenarios x settings x seeds as Ray tasks, each trial a run (pip install 'usvnav[sweep]')",
    "reproduce": "every paper scenario with the baselines, as DIR/REPORT.md",
    "demo": "train the default scenario (Fig. 10d) from scratch and write its figures",
}
"""The one-line help of each command in ``usvnav --help`` (here, so that listing them imports no command)."""


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit status 2."""

    def error(self, message: str) -> NoReturn:
        print(f"usvnav: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def number(text: str, kind: type, ok: Any, what: str) -> Any:
    """Parse an option value as ``kind`` (int or float, finite) that satisfies ``ok``, else one clear line."""
    try:
        v = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if not (math.isfinite(v) and ok(v)):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return v


def positive_float(text: str) -> float:
    result: float = number(text, float, lambda v: v > 0, "a positive number")
    return result


def non_negative_float(text: str) -> float:
    result: float = number(text, float, lambda v: v >= 0, "a number >= 0")
    return result


def positive_int(text: str) -> int:
    result: int = number(text, int, lambda v: v >= 1, "a positive integer")
    return result


def finite(text: str) -> float:
    result: float = number(text, float, lambda v: True, "a finite number")
    return result


def bounded_int(lo: int, hi: int, what: str) -> Any:
    def parse(text: str) -> int:
        result: int = number(text, int, lambda v: lo <= v <= hi, f"{what} from {lo} to {hi}")
        return result

    return parse


def seed(text: str) -> int:
    result: int = number(text, int, lambda v: v >= 0, "a non-negative integer")
    return result


def step_px(text: str) -> float:
    result: float = number(text, float, lambda v: 0.1 <= v <= MAX_SIDE, f"a step length of 0.1 to {MAX_SIDE} px")
    return result


def add_sea_flags(
    p: argparse.ArgumentParser, what: str, vessel_default: str | None = "otter", shown: str | None = None
) -> None:
    """``--current``, ``--wind`` and ``--vessel``, their help starting with ``what`` (e.g. "time-optimal");
    ``shown``: the vessel default the help names when the flag's own value is None (not given)."""
    p.add_argument("--current", metavar="SPEC", help=f"{what}: the current ({CURRENT_SPECS}; m/s, degrees true "
                   "it flows to)")  # fmt: skip
    p.add_argument("--wind", metavar="SPEED,DIR", help=f"{what}: the wind (m/s, degrees it blows from): leeway")
    default = f"default {vessel_default or shown}"
    p.add_argument("--vessel", choices=VESSEL_CHOICES, default=vessel_default,
                   help=f"{what}: the vessel model ({default})")  # fmt: skip


FIGURE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")
"""The figure formats a ``--plot``/``--figure`` file may name (matplotlib's, by suffix)."""


def check_outputs(
    outputs: dict[str, Any],
    figures: tuple[str, ...] = (),
    inputs: tuple[Any, ...] = (),
    suffixes: dict[str, str] | None = None,
    sidecars: tuple[str, ...] = (),
) -> None:
    """Check, before any work starts, every output file the options name (flag -> path or None): its folder can
    be written; a ``figures`` flag names a figure format and a ``suffixes`` flag its one suffix; no two outputs
    (with the sidecar ``NAME.json`` of each ``sidecars`` flag) are one file, and none is an input file. One line
    naming the flag otherwise: a plan, a bench or a build never runs to fail at its end, nor overwrites its map."""
    from usvnav.io import writable

    taken: dict[Path, str] = {}
    for path in inputs:
        if path is not None and Path(path).is_file():
            taken[Path(path).resolve()] = f"the input {path}"
    for flag, path in outputs.items():
        if path is None:
            continue
        suffix = Path(path).suffix.lower()
        if flag in figures and suffix not in FIGURE_SUFFIXES:
            raise CliError(f"{flag} {path}: a figure is one of {', '.join(FIGURE_SUFFIXES)}")
        want = (suffixes or {}).get(flag)
        if want is not None and suffix != want:
            raise CliError(f"{flag} {path}: the file must end in {want}")
        writable(path, flag)
        for target in (Path(path), *([Path(path).with_suffix(".json")] if flag in sidecars else [])):
            key, own = (
                target.resolve(),
                f"{flag} {target}" if target == Path(path) else f"the sidecar {target} of {flag}",
            )
            both_sidecars = taken.get(key, "").startswith("the sidecar") and own.startswith("the sidecar")
            if key in taken and not both_sidecars:  # --png m.png --npy m.npy share one (identical) sidecar
                raise CliError(f"{flag} {path} would overwrite {taken[key]}: give another file")
            taken[key] = own
