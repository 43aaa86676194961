"""Can the flexible formation's task be solved at all under its shield? (docs/results/formation_reachability.md)

Searches every joint action a scenario's shield allows from the scenario start (:func:`usvnav.planners.
formation_search`: breadth first, states within 0.5 px merged, a beam of ``--width`` where a depth holds more) and
reports the arrivals and those that solve the task as training judges it (:meth:`FormationCore.solves`). A
*complete* search with no solving arrival proves that no policy under that shield solves the task from that
start, however it is trained: the shield, not the learner, is then what to change. Usage::

    python benchmarks/formation_reachability.py                                   # the flexible scenarios
    python benchmarks/formation_reachability.py --scenarios fig14d --set shape_shield=off --set speed=20
    python benchmarks/formation_reachability.py --scenarios fig17a,fig17b --set shield=3 --every-depth

``--every-depth`` searches on past the first solving depth (to the episode's length), so "least leader turns"
is the smallest heading-change sum of the leader over every solving arrival found, not only the shortest ones:
what the straightest route under that shield turns (Fig. 17's clause).
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import numpy as np

from usvnav.evaluation.metrics import path_metrics
from usvnav.experiments.scenarios import scenario_config
from usvnav.experiments.sweep import parse_set
from usvnav.machine import measured_on
from usvnav.planners.formation_search import formation_search

FLEXIBLE = ("fig14a", "fig14b", "fig14c", "fig14d", "fig16", "fig17b")


def leader_turns_deg(core: Any, path: np.ndarray) -> float:
    """The leader's heading-change sum along a search path (the metric ``usvnav eval`` reports)."""
    return float(path_metrics(core.grid, path[:, 0, :], core.raster)["heading_change_sum_deg"])


def reachability(name: str, settings: dict[str, Any], width: int, every_depth: bool = False) -> dict[str, Any]:
    """The search from scenario ``name``'s start with its env settings changed by ``settings``."""
    cfg = scenario_config(name)
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, **settings))
    core = cfg.make_core(cfg.load_grid(), 1, evaluation=True)
    core.reset_envs(np.array([0]))
    found = formation_search(core, width=width, stop_at_solve=not every_depth)
    row: dict[str, Any] = {
        "scenario": name,
        "settings": ", ".join(f"{k}={v}" for k, v in settings.items()) or "the scenario's",
        "search": "complete" if found.complete else f"beam of {width:,}",
        "most states": max(found.states_per_depth, default=0),
        "arrivals": len(found.arrivals),
        "solving": len(found.solving),
        "wall s": round(found.wall_s, 1),
    }
    if found.solving:
        path = found.solving[0]
        report = core.shape_report(path)
        row["steps"] = len(path) - 1
        row["clearance px"] = round(min(core.raster.path_clearance(path[:, k, :2]) for k in range(3)), 1)
        share = report["fraction_in_shape_outside_narrows"]
        row["in shape outside narrows"] = "-" if share is None else f"{share:.0%}"
        row["least leader turns deg"] = round(min(leader_turns_deg(core, p) for p in found.solving))
    elif found.arrivals:
        reports = [core.shape_report(p) for p in found.arrivals]
        row["arrivals in shape"] = sum(r["arrives_in_shape"] for r in reports)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=",".join(FLEXIBLE))
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a FormationConfig setting")
    ap.add_argument("--width", type=int, default=20_000, help="most states kept per depth")
    ap.add_argument("--every-depth", action="store_true", help="search on past the first solving depth")
    args = ap.parse_args()
    settings = {}
    for text in args.set:
        key, values = parse_set(text)
        if len(values) != 1:
            ap.error(f"--set {text!r}: one value per setting")
        settings[key] = values[0]
    rows = [reachability(name, settings, args.width, args.every_depth) for name in args.scenarios.split(",")]
    keys = list(dict.fromkeys(k for r in rows for k in r))
    print(measured_on() + "\n")
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(str(r.get(k, "-")) for k in keys) + " |")


if __name__ == "__main__":
    main()
