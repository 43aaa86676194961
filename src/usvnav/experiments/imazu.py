"""``usvnav bench imazu``: the 22 Imazu encounter situations on open water, every method, judged target by target.

The own ship sails north at ``speed_mps``; in each situation one to three targets are laid out to meet it at one
point after ``tcpa_s`` s (:func:`usvnav.traffic.imazu.imazu_situation`), keeping course and speed. Each method's
route is judged by :func:`usvnav.traffic.judge.judge` (CPA, encounter and rule at first risk, compliance, the
ship domain) and its time against the same method's route on empty water. Methods: ``rl`` (the generalist with
the traffic lookahead, :mod:`usvnav.planners.rl_traffic`, on an open-water map of ``metres_per_px`` and legs of
``leg_m``) and ``vo`` (the velocity-obstacle baseline, :mod:`usvnav.planners.vo`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.traffic import IMAZU, Rules, imazu_situation, judge
from usvnav.traffic.judge import EncounterReport
from usvnav.traffic.report import encounter_json
from usvnav.traffic.targets import Targets

IMAZU_METHODS = ("rl", "vo")
GOAL_M = 50.0
"""Arrived within this of the goal (the goal area's half-size for rl)."""


@dataclass(frozen=True)
class ImazuSettings:
    """The bench's setting: the own speed and the time to the meeting, the rl planner's chart scale and legs, the
    judge's rules (metres, seconds)."""

    speed_mps: float = 5.0
    tcpa_s: float = 600.0
    metres_per_px: float = 5.0
    leg_m: float = 100.0
    rules: Rules = field(default_factory=Rules)

    @property
    def reach_m(self) -> float:
        """The distance every ship starts from the meeting point."""
        return self.speed_mps * self.tcpa_s


def _rl_route(agent: Any, s: ImazuSettings, targets_m: Targets) -> tuple[np.ndarray, np.ndarray]:
    """The generalist's timed route ``(t_s, xy_m)`` among ``targets_m`` (metres, m/s; none: empty water)."""
    from usvnav.maps.grid import OccupancyGrid, Scenario
    from usvnav.planners import LOOKAHEAD
    from usvnav.planners.rl import Traffic, plan_missions

    mpp = s.metres_per_px
    side = int(math.ceil(2 * s.reach_m / mpp)) + 200
    grid = OccupancyGrid(np.zeros((side, side), bool), "open water", None, mpp)
    meet = side / 2 * mpp
    mission = Scenario((meet / mpp, (meet - s.reach_m) / mpp, math.pi / 2), (meet / mpp, (meet + s.reach_m) / mpp),
                       GOAL_M / mpp)  # fmt: skip
    shifted = Targets(targets_m.ids, tuple(r + np.array([0, meet, meet, 0, 0]) for r in targets_m.rows))
    traffic = Traffic(shifted.scaled(1 / mpp), s.speed_mps / mpp, s.rules.in_units(mpp))
    ro, _ = plan_missions(agent, agent.config, grid, [mission], s.leg_m / mpp, LOOKAHEAD, 0.0, traffic)
    n = int(ro.steps[0])
    xy = ro.paths[: n + 1, 0, :2] * mpp - meet
    return np.arange(n + 1) * s.leg_m / s.speed_mps, xy


def _vo_route(s: ImazuSettings, targets_m: Targets) -> tuple[np.ndarray, np.ndarray]:
    from usvnav.planners.vo import vo_route

    return vo_route((0.0, -s.reach_m), 0.0, s.speed_mps, (0.0, s.reach_m), targets_m, s.rules)


def _route(method: str, agent: Any, s: ImazuSettings, targets_m: Targets) -> tuple[np.ndarray, np.ndarray]:
    return _rl_route(agent, s, targets_m) if method == "rl" else _vo_route(s, targets_m)


def _row(method: str, n: int, t: np.ndarray, xy: np.ndarray, reports: list[EncounterReport], empty_s: float,
         s: ImazuSettings) -> dict[str, Any]:  # fmt: skip
    arrived = bool(np.hypot(*(xy[-1] - np.array([0.0, s.reach_m]))) <= GOAL_M * math.sqrt(2))
    return {
        "method": method,
        "situation": n,
        "arrived": arrived,
        "time_s": float(t[-1]),
        "time_lost": float(t[-1] / empty_s - 1.0) if arrived else None,
        "collision": any(r.collided for r in reports),
        "domain_intruded": any(r.intruded for r in reports),
        "complies": all(r.complies is not False for r in reports),
        "encounters": [encounter_json(r) for r in reports],
        "route": {"t_s": [float(v) for v in t], "xy_m": [[float(a), float(b)] for a, b in xy]},
    }


def imazu_bench(
    methods: list[str], policy: Any = None, settings: ImazuSettings | None = None, situations: list[int] | None = None,
) -> dict[str, Any]:  # fmt: skip
    """Every method on every situation (``situations``: a subset, default all 22): per situation and method the
    route, its verdicts and the time lost; ``summary`` per method."""
    s = settings or ImazuSettings()
    agent = None
    if "rl" in methods:
        from usvnav.training.runs import load_generalist

        agent = load_generalist(policy)
    empty = Targets((), ())
    rows = []
    for method in methods:
        empty_s = float(_route(method, agent, s, empty)[0][-1])
        for n in situations or list(IMAZU):
            targets = imazu_situation(n, s.speed_mps, s.tcpa_s).targets
            t, xy = _route(method, agent, s, targets)
            reports = judge(t, xy, targets, s.rules, initial_course_deg=0.0)
            rows.append(_row(method, n, t, xy, reports, empty_s, s))
    return {"settings": {**asdict(s), "rules": asdict(s.rules)}, "rows": rows, "summary": summarise(rows, methods)}


def summarise(rows: list[dict[str, Any]], methods: list[str]) -> dict[str, Any]:
    """Per method: situations, arrivals, collisions, intrusions, compliance (all rules, and rule by rule), and the
    median time lost over the arrivals."""
    out = {}
    for method in methods:
        mine = [r for r in rows if r["method"] == method]
        lost = [r["time_lost"] for r in mine if r["time_lost"] is not None]
        by_rule: dict[str, list[int]] = {}
        for r in mine:
            for e in r["encounters"]:
                if e["rule"] is not None:
                    key = f"rule {e['rule']} ({e['encounter']})"
                    tally = by_rule.setdefault(key, [0, 0])
                    tally[0] += bool(e["complies"])
                    tally[1] += 1
        out[method] = {
            "situations": len(mine),
            "arrived": sum(r["arrived"] for r in mine),
            "collisions": sum(r["collision"] for r in mine),
            "domain_intrusions": sum(r["domain_intruded"] for r in mine),
            "complies": sum(r["complies"] for r in mine),
            "median_time_lost": float(np.median(lost)) if lost else None,
            "by_rule": {k: {"complied": v[0], "encounters": v[1]} for k, v in sorted(by_rule.items())},
        }
    return out


def imazu_table(result: dict[str, Any]) -> str:
    """RESULTS.md: the totals per method, rule by rule, then situation by situation and target by target."""
    from usvnav.machine import measured_on

    s, rules = result["settings"], result["settings"]["rules"]
    lines = [
        f"# The Imazu situations: {s['speed_mps']:g} m/s, every ship {s['tcpa_s']:g} s from the meeting point", "",
        f"Ship domain {rules['domain_radius']:g} m; risk: CPA under {rules['risk_dcpa']:g} m within "
        f"{rules['risk_tcpa_s']:g} s; apparent alteration {rules['apparent_deg']:g} deg; stand on for "
        f"{rules['stand_on_share']:g} of the time to the CPA. rl: legs of {s['leg_m']:g} m on a chart of "
        f"{s['metres_per_px']:g} m/px. {measured_on()}", "",
        "| method | situations | arrived | collisions | domain intrusions | every rule kept | median time lost |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]  # fmt: skip
    for method, m in result["summary"].items():
        lost = "n/a" if m["median_time_lost"] is None else f"{100 * m['median_time_lost']:.1f}%"
        lines.append(f"| {method} | {m['situations']} | {m['arrived']} | {m['collisions']} | "
                     f"{m['domain_intrusions']} | {m['complies']} | {lost} |")  # fmt: skip
    lines += ["", "| method | rule | kept / encounters |", "|---|---|---:|"]
    for method, m in result["summary"].items():
        for rule, v in m["by_rule"].items():
            lines.append(f"| {method} | {rule} | {v['complied']} / {v['encounters']} |")
    lines += ["", "| method | situation | arrived | time lost | target | encounter | rule | CPA m | intruded | "
              "complies | why |", "|---|---:|---|---:|---|---|---:|---:|---|---|---|"]  # fmt: skip
    for r in result["rows"]:
        lost = "" if r["time_lost"] is None else f"{100 * r['time_lost']:.1f}%"
        for k, e in enumerate(r["encounters"]):
            first = f"| {r['method']} | {r['situation']} | {'yes' if r['arrived'] else 'no'} | {lost} |"
            kept = "" if e["complies"] is None else "yes" if e["complies"] else "no"
            cpa = "n/a" if e["cpa_m"] is None else f"{e['cpa_m']:.0f}"
            lines.append(f"{first if k == 0 else '| | | | |'} {e['target']} | {e['encounter'] or 'none'} | "
                         f"{e['rule'] or ''} | {cpa} | {'yes' if e['domain_intruded'] else 'no'} | {kept} | "
                         f"{e['why']} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def _figures(result: dict[str, Any], out: Path, animate: list[int]) -> list[Path]:
    """Per situation ``imazu_NN.png`` (every method's route, the targets, the domains at the CPAs) and for
    ``animate`` the GIF ``imazu_NN.gif``."""
    from usvnav.evaluation.traffic_plots import animate_encounter, plot_encounter

    s = result["settings"]
    written = []
    for n in sorted({r["situation"] for r in result["rows"]}):
        mine = [r for r in result["rows"] if r["situation"] == n]
        own = {r["method"]: (np.asarray(r["route"]["t_s"]), np.asarray(r["route"]["xy_m"])) for r in mine}
        targets = imazu_situation(n, s["speed_mps"], s["tcpa_s"]).targets
        cpa = {e["target"]: e["cpa_t_s"] for e in mine[0]["encounters"] if e["cpa_t_s"] is not None}
        title = f"Imazu {n}: " + ", ".join(f"{r['method']} {'kept the rules' if r['complies'] else 'broke a rule'}"
                                           for r in mine)  # fmt: skip
        png = out / f"imazu_{n:02d}.png"
        plot_encounter(png, own, targets, s["rules"]["domain_radius"], title, cpa_t_s=cpa)
        written.append(png)
        if n in animate:
            gif = out / f"imazu_{n:02d}.gif"
            animate_encounter(gif, own, targets, s["rules"]["domain_radius"], title)
            written.append(gif)
    return written


def run_imazu(
    out: Path, methods: list[str], policy: Any = None, settings: ImazuSettings | None = None,
    animate: list[int] | None = None, situations: list[int] | None = None,
) -> dict[str, Any]:  # fmt: skip
    """``usvnav bench imazu``: the bench written to ``out`` (results.json, RESULTS.md, a figure per situation,
    the GIFs of ``animate``); returns the result."""
    from usvnav.io import atomic_write_files, json_bytes

    for n in list(animate or []) + list(situations or []):
        if n not in IMAZU:
            raise ValueError(f"Imazu situation {n} does not exist: they are numbered 1 to 22")
    result = imazu_bench(methods, policy, settings, situations)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_files({out / "results.json": json_bytes(result), out / "RESULTS.md": imazu_table(result).encode()})
    _figures(result, out, list(animate or []))
    return result
