"""``usvnav bench``: fixed-seed mission sets on maps a policy has never seen, and every method on the same missions.

Suites: ``generated`` (procedural maps from seeds far from any training or evaluation seed), ``paper`` (the five
named maps of the paper), ``harbours`` (the shipped real-harbour presets and any map files given). A mission is a
start pose and a goal area connected through water kept 2 px from land (fast marching); the mission set of a suite
is a function of its seed and size only (tested). Methods: ``rl`` (a trained generalist, greedy, all missions of a
map in one batch), ``rl-lookahead`` (the same policy trying every move :data:`usvnav.planners.LOOKAHEAD`
steps ahead before it decides: the rollout algorithm), ``fmm`` (gradient descent on the fast-marching field),
``astar`` (8-connected grid shortest path) and ``apf`` (the artificial potential field of the paper's ref. 4). Per
method: arrival collision-free, collision, timeout, path length over the geodesic, minimum clearance, and the
decision time per vessel-step (rl) or the planning time per mission (planners).

In a current (:class:`Sea`: ``--current``, ``--wind``, ``--vessel``) every plan is sailed through the single USV's
physics (the vessel model, the current on the track sailed, the exact collision test) by the crabbing autopilot of
:func:`usvnav.planners.follow.follow_routes`, departing at time 0, and judged on what it sailed; ``time-optimal``
plans with the current (:func:`usvnav.planners.time_optimal.time_optimal_plan`), and its plan's arrival time ``T*``
is every method's reference (``time_ratio``: arrival time over ``T*``). The ``rl`` methods need a generalist that
observes the current, which does not exist yet: refused in a current.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.io import atomic_write_files, json_bytes, writable
from usvnav.machine import measured_on
from usvnav.maps import NAMED_MAPS, load_map, named_map
from usvnav.maps.geometry import CollisionRaster
from usvnav.maps.grid import OccupancyGrid, Scenario
from usvnav.maps.missions import build_pool
from usvnav.maps.procedural import generated_map
from usvnav.planners.rl import START_LOOKAHEAD
from usvnav.stats import wilson_interval
from usvnav.training.runs import load_generalist

SUITES = ("generated", "paper", "harbours")
MAPS_SUITES = ("harbours",)
"""The suites that take more maps (``extra_maps``, ``--maps``); the others run fixed maps."""
METHODS = ("rl", "rl-lookahead", "fmm", "astar", "apf", "time-optimal")
CALM_METHODS = METHODS[:5]
"""The methods a calm-water bench runs by default."""
SEA_METHODS = ("fmm", "astar", "apf", "time-optimal")
"""The methods of a bench in a current (the default there)."""
BENCH_MAP_SEED = 2_000_000
"""Generated bench maps start at this seed (training uses 0.., evaluation during training 1,000,000..)."""
HARBOURS = ("portsmouth", "plymouth", "poole", "falmouth", "milford-haven")
"""The shipped real-harbour presets; none is ever trained on."""
GOAL_HALF = 10.0


@dataclass(frozen=True)
class Sea:
    """The sea a bench sails its missions in (see the module docstring)."""

    current: str | None = None
    """A current spec of :func:`usvnav.sea.currents.parse_current` (None: calm water)."""
    wind: str | None = None
    """SPEED,DIR of the wind (its leeway drift)."""
    vessel: str = "otter"
    """The vessel model (:data:`usvnav.sea.vessel.VESSELS`)."""

    @property
    def active(self) -> bool:
        return bool(self.current or self.wind)


@dataclass(frozen=True)
class SuiteMap:
    name: str
    grid: OccupancyGrid
    speed: float
    """px per step of the missions on this map."""


def suite_maps(suite: str, extra: list[str] | None = None) -> list[SuiteMap]:
    """The maps of a suite with the speed its missions sail at."""
    if suite == "generated":
        return [SuiteMap(f"gen-{s}", generated_map(BENCH_MAP_SEED + s), 25.0) for s in range(20)]
    if suite == "paper":
        return [SuiteMap(n, named_map(n), 30.0) for n in NAMED_MAPS]
    if suite == "harbours":
        return [SuiteMap(n, load_map(n), 20.0) for n in (*HARBOURS, *(extra or []))]
    raise ValueError(f"unknown bench suite {suite!r}; known: {', '.join(SUITES)}")


def missions(
    grid: OccupancyGrid, n: int, seed: int, speed: float, min_px: float = 60.0, max_px: float = 700.0
) -> list[Scenario]:
    """``n`` missions on one map from ``seed``: goals drawn with their fast-marching fields, starts among the
    cells connected to them within ``min_px``..``max_px`` of geodesic, headings within 90 deg of the goal and
    sailable at ``speed`` (see :func:`mission_set_with_geodesics`)."""
    return mission_set_with_geodesics(grid, n, seed, speed, min_px, max_px)[0]


HEADING_DRAWS = 16
START_DRAWS = 64


def mission_set_with_geodesics(
    grid: OccupancyGrid, n: int, seed: int, speed: float, min_px: float = 60.0, max_px: float = 700.0
) -> tuple[list[Scenario], list[float]]:
    """:func:`missions` and the geodesic distance (px) of each start, read from the pool's own fields.

    A start pose from which every sequence of :data:`START_LOOKAHEAD` moves (13 heading changes of at most
    60 deg, ``speed`` px each: 240 px at 20 px) hits land is doomed, whatever the planner, for a vessel that
    turns like the paper's: a creek narrower than its turn with the bow to the dead end, say (exact:
    :func:`usvnav.envs.generalist.sailable`). Its heading is redrawn, and after :data:`HEADING_DRAWS` doomed
    headings the whole mission. (Until 2026-12-15 the bench looked 3 moves ahead and kept a mission after 16
    doomed headings: every mission ``rl-lookahead`` lost on the harbours' mission sets 0-2, 6 of 600, was doomed
    within 12 moves.)"""
    from usvnav.envs.generalist import sailable

    rng = np.random.default_rng(seed)
    goals = max(1, math.ceil(n / 5))
    pool = build_pool([grid], goals, rng, GOAL_HALF, min_px, max_px)
    entry, xy = pool.sample(rng, n)
    bearing = np.arctan2(pool.goals[entry, 1] - xy[:, 1], pool.goals[entry, 0] - xy[:, 0])
    phi = bearing + rng.uniform(-math.pi / 2, math.pi / 2, n)
    raster = CollisionRaster.build(grid, 0)
    v = np.full(n, float(speed))
    bad = np.arange(n)
    for draw in range(1, START_DRAWS * HEADING_DRAWS + 1):
        bad = bad[~sailable(raster, xy[bad, 0], xy[bad, 1], phi[bad], v[bad], START_LOOKAHEAD)]
        if bad.size == 0:
            break
        if draw % HEADING_DRAWS == 0:  # no heading within 90 deg of the goal sails off from here
            entry[bad], xy[bad] = pool.sample(rng, bad.size)
            bearing[bad] = np.arctan2(pool.goals[entry[bad], 1] - xy[bad, 1], pool.goals[entry[bad], 0] - xy[bad, 0])
        phi[bad] = bearing[bad] + rng.uniform(-math.pi / 2, math.pi / 2, bad.size)
    else:
        raise ValueError(f"map {grid.name!r}: no start pose sails {START_LOOKAHEAD} moves of {speed:g} px")
    out = [
        Scenario((float(x), float(y), math.remainder(p, 2 * math.pi)), (float(gx), float(gy)), GOAL_HALF)
        for (x, y), p, (gx, gy) in zip(xy, phi, pool.goals[entry])
    ]
    return out, [float(g) for g in pool.geodesic(entry, xy[:, 0], xy[:, 1])]


def bench(
    suite: str,
    n: int,
    methods: list[str],
    policy: Path | None,
    out: Path,
    seed: int = 0,
    extra_maps: list[str] | None = None,
    log: Any = print,
    sea: Sea | None = None,
    clearance_m: float | None = None,
) -> dict[str, Any]:
    """Run a suite and write ``out/results.json``, ``out/RESULTS.md`` and ``out/bench.png``; returns the summary.
    ``sea``: sail every plan in that current (the module docstring). ``clearance_m``: every method keeps this
    margin from land (px on maps without a scale), each arrival checked independently (:func:`_run_margin`)."""
    from usvnav.evaluation.plots import plot_bench

    sea = sea if sea is not None and sea.active else None
    _check_methods(methods, sea)
    if extra_maps is not None and suite not in MAPS_SUITES:
        raise ValueError(f"bench {suite} runs its own fixed maps; more maps go to the {', '.join(MAPS_SUITES)} suite")
    check_out(out)
    maps = suite_maps(suite, extra_maps)
    counts = [n // len(maps) + (1 if k < n % len(maps) else 0) for k in range(len(maps))]
    rows: list[dict[str, Any]] = []
    agent = load_generalist(policy) if {"rl", "rl-lookahead"} & set(methods) else None
    cfg = agent.config if agent is not None else None
    for k, (sm, count) in enumerate(zip(maps, counts)):
        if count == 0:
            continue
        mission_set, geodesic = mission_set_with_geodesics(sm.grid, count, seed * 1000 + k, sm.speed)
        shared: dict[str, Any] = {}  # the margin's missions and fast marching's plans, once per map
        reference = _time_optimal(sm, mission_set, sea) if sea is not None else None
        for method in methods:
            t0 = time.perf_counter()
            if sea is not None:
                assert reference is not None
                rows += _run_sea(method, sm, mission_set, geodesic, sea, reference)
            elif clearance_m:
                rows += _run_margin(method, sm, mission_set, clearance_m / sm.grid.metres_per_px, agent, cfg, shared)
            else:
                rows += _run(method, sm, mission_set, geodesic, agent, cfg)
            log(f"{suite}: {sm.name} {method}: {count} missions in {time.perf_counter() - t0:.1f} s")
    summary = {m: _summarise([r for r in rows if r["method"] == m]) for m in methods}
    per_map = {sm.name: {m: _summarise([r for r in rows if r["method"] == m and r["map"] == sm.name])
                         for m in methods} for sm, count in zip(maps, counts) if count}  # fmt: skip
    results: dict[str, Any] = {"suite": suite, "n": n, "seed": seed, "summary": summary, "per_map": per_map,
                               "missions": rows}  # fmt: skip
    if sea is not None:
        results["sea"] = {"vessel": sea.vessel, "current": sea.current, "wind": sea.wind}
    if clearance_m:
        results["clearance_m"] = clearance_m
        results["margin"] = _margin_summary(rows, methods)
    text = _table(suite, n, seed, summary, per_map, sea)
    if clearance_m:
        text += _margin_table(results["margin"], clearance_m)
    atomic_write_files({out / "results.json": json_bytes(results), out / "RESULTS.md": text.encode()})  # one unit
    plot_bench(results, out / "bench.png")
    return summary


def check_out(out: Path) -> None:
    """Refuse, before any work, an ``--out`` the bench could not write its files into: an existing file, a folder
    that cannot be made or written (:class:`usvnav.io.WriteError`)."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a folder (the bench writes results.json, RESULTS.md, bench.png)")
    writable(out / "results.json", "bench results")


def _check_methods(methods: list[str], sea: Sea | None) -> None:
    if not methods:
        raise ValueError(f"a bench needs at least one method of {', '.join(METHODS)}")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown method(s) {', '.join(unknown)}; known: {', '.join(METHODS)}")
    if len(set(methods)) < len(methods):
        raise ValueError(f"a method named twice in {', '.join(methods)}")
    if sea is not None and {"rl", "rl-lookahead"} & set(methods):
        raise ValueError("the generalist does not observe a current yet: in a current bench "
                         f"{', '.join(SEA_METHODS)}")  # fmt: skip
    if sea is None and "time-optimal" in methods:
        raise ValueError("time-optimal is the bench's reference in a current: give --current (or --wind)")


def _run(
    method: str, sm: SuiteMap, mission_set: list[Scenario], geodesic: list[float], agent: Any, cfg: Any
) -> list[dict[str, Any]]:
    from usvnav.evaluation.metrics import path_metrics

    rows = []
    if method in ("rl", "rl-lookahead"):
        from usvnav.planners import LOOKAHEAD
        from usvnav.planners.rl import plan_missions

        lookahead = LOOKAHEAD if method == "rl-lookahead" else 0
        ro, core = plan_missions(agent, cfg, sm.grid, mission_set, sm.speed, lookahead)
        per_step = ro.decision_s / max(int(ro.steps.max()), 1) / len(mission_set)
        for i, sc in enumerate(mission_set):
            path = ro.paths[: ro.steps[i] + 1, i]
            m = path_metrics(sm.grid, path) if not ro.collision[i] else {}  # map frame, not the atlas's
            rows.append(_row(sm, method, sc, bool(ro.success[i]), bool(ro.collision[i]), m, geodesic[i], per_step))
        return rows
    from usvnav.planners.apf import apf_plan
    from usvnav.planners.astar import grid_plan
    from usvnav.planners.common import with_headings
    from usvnav.planners.fmm import fmm_plan

    planner = {"fmm": fmm_plan, "astar": grid_plan, "apf": apf_plan}[method]
    for sc, g in zip(mission_set, geodesic):
        plan = planner(sm.grid, sc, margin=2)
        m = path_metrics(sm.grid, with_headings(plan.points, sc.start[2])) if plan.success else {}
        rows.append(_row(sm, method, sc, plan.success, plan.collision, m, g, plan.planning_s))
    return rows


def _run_margin(
    method: str, sm: SuiteMap, mission_set: list[Scenario], clearance_px: float, agent: Any, cfg: Any,
    shared: dict[str, Any],
) -> list[dict[str, Any]]:  # fmt: skip
    """The missions of one map keeping ``clearance_px`` from land (:mod:`usvnav.planners.clearance`): the rl
    methods sail each mission's ``inner`` mission with the margin as land, the search planners plan on the
    margin's raster. Each row also says whether fast marching finds a route keeping the margin (``feasible``,
    the rl methods' yardstick), the route's least exact clearance (``kept_px``, from
    :func:`usvnav.maps.margin.route_clearance`, not the planner's own test) and its length against the
    margin-keeping geodesic."""
    from usvnav.evaluation.metrics import path_metrics
    from usvnav.planners.clearance import margin_report, search_on_margin, with_leads
    from usvnav.planners.common import polyline_collides, with_headings

    rows = []
    if not shared:
        shared.update(_margin_missions(sm, mission_set, clearance_px))
    inner, kept_missions, geodesics = shared["inner"], shared["missions"], shared["geodesics"]
    for sc, why in shared["refused"]:
        rows.append({**_row(sm, method, sc, False, False, {}, math.nan, 0.0), "feasible": False, "kept_px": None,
                     "clearance_px": clearance_px, "reason": why})  # fmt: skip
    fmm = shared["fmm"]
    if method in ("rl", "rl-lookahead") and inner:
        from usvnav.planners import LOOKAHEAD
        from usvnav.planners.rl import plan_missions

        lookahead = LOOKAHEAD if method == "rl-lookahead" else 0
        ro, _ = plan_missions(agent, cfg, sm.grid, [mm.inner for mm in inner], sm.speed, lookahead, clearance_px)
        per_step = ro.decision_s / max(int(ro.steps.max()), 1) / len(inner)
        results = [(with_leads(mm, ro.paths[: ro.steps[i] + 1, i, :2], bool(ro.success[i])), bool(ro.success[i]),
                    per_step) for i, mm in enumerate(inner)]  # fmt: skip
        reasons = ["" if ro.success[i] else "ran into the margin" if ro.collision[i] else "out of steps"
                   for i in range(len(inner))]  # fmt: skip
    else:
        plans = fmm if method == "fmm" else [search_on_margin(method, mm) for mm in inner]
        results = [(with_leads(mm, p.points, p.success), p.success, p.planning_s) for mm, p in zip(inner, plans)]
        reasons = ["" if p.success else "touched land" if p.collision else "no path" for p in plans]
    for i, (mm, sc, (pts, ok, seconds)) in enumerate(zip(inner, kept_missions, results)):
        collision = polyline_collides(sm.grid, np.asarray(pts, np.float64))
        m = path_metrics(sm.grid, with_headings(pts, sc.start[2])) if ok and not collision else {}
        kept = margin_report(mm, sm.grid, pts, ok)["clearance_kept_px"] if m else None  # between leaving and entering
        row = _row(sm, method, sc, ok and not collision, collision, m, geodesics[i], seconds)
        rows.append({**row, "feasible": bool(fmm[i].success), "kept_px": kept, "clearance_px": clearance_px,
                     "reason": reasons[i] if not row["success"] else ""})  # fmt: skip
    return rows


def _margin_missions(sm: SuiteMap, mission_set: list[Scenario], clearance_px: float) -> dict[str, Any]:
    """What every method of a margin bench shares on one map: the missions inside the margin, those refused (with
    the reason), their margin-keeping geodesics and fast marching's plans."""
    from usvnav.planners.clearance import MarginError, margin_geodesic_at_start, margin_mission, search_on_margin

    inner, kept, refused = [], [], []
    for sc in mission_set:
        try:
            inner.append(margin_mission(sm.grid, sc, clearance_px))
            kept.append(sc)
        except MarginError as error:
            refused.append((sc, str(error)))
    return {"inner": inner, "missions": kept, "refused": refused,
            "geodesics": [margin_geodesic_at_start(mm) for mm in inner],
            "fmm": [search_on_margin("fmm", mm) for mm in inner]}  # fmt: skip


def _margin_summary(rows: list[dict[str, Any]], methods: list[str]) -> dict[str, Any]:
    """Per method: arrivals among the missions on which fast marching keeps the margin, the arrivals that fall
    short of the margin by the independent exact clearance (must be none), and the median path over the
    margin-keeping geodesic."""
    out = {}
    for method in methods:
        mine = [r for r in rows if r["method"] == method]
        feasible = [r for r in mine if r["feasible"]]
        arrived = [r for r in mine if r["success"]]
        short = [r for r in arrived if r["kept_px"] is None or r["kept_px"] < r["clearance_px"] * (1 - 1e-9)]
        ratios = [r["ratio"] for r in arrived if math.isfinite(r["ratio"])]
        out[method] = {
            "missions": len(mine),
            "fmm_keeps_margin": len(feasible),
            "arrived_where_fmm_does": sum(r["success"] for r in feasible),
            "arrived_where_fmm_does_rate": sum(r["success"] for r in feasible) / len(feasible) if feasible else None,
            "arrivals_short_of_margin": len(short),
            "median_ratio_to_margin_geodesic": float(np.median(ratios)) if ratios else None,
        }
    return out


def _margin_table(margin: dict[str, Any], clearance_m: float) -> str:
    lines = ["", f"Keeping {clearance_m:g} m from land (independent exact clearance of every arrival):", "",
             "| method | missions | fmm keeps the margin | arrived there | arrivals short of the margin | "
             "median path / margin geodesic |", "|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for method, m in margin.items():
        rate = m["arrived_where_fmm_does_rate"]
        ratio = m["median_ratio_to_margin_geodesic"]
        share = f" ({rate:.1%})" if rate is not None else ""
        lines.append(
            f"| {method} | {m['missions']} | {m['fmm_keeps_margin']} | {m['arrived_where_fmm_does']}{share} | "
            f"{m['arrivals_short_of_margin']} | " + (f"{ratio:.3f} |" if ratio is not None else "- |")
        )
    return "\n".join(lines) + "\n"


def _time_optimal(sm: SuiteMap, mission_set: list[Scenario], sea: Sea) -> list[Any]:
    """The time-optimal plan of each mission in the sea (departing at time 0): the sea bench's reference."""
    from usvnav.planners.time_optimal import time_optimal_plan
    from usvnav.sea.currents import parse_current
    from usvnav.sea.vessel import VESSELS

    field = parse_current(sea.current, sm.grid, sea.wind)
    return [time_optimal_plan(sm.grid, sc, field, VESSELS[sea.vessel].speed_mps, 0.0) for sc in mission_set]


def _run_sea(
    method: str, sm: SuiteMap, mission_set: list[Scenario], geodesic: list[float], sea: Sea, reference: list[Any]
) -> list[dict[str, Any]]:
    """Each mission's ``method`` plan sailed in the sea (a plan that fails is not sailed), rows with its time."""
    from usvnav.evaluation.metrics import path_metrics
    from usvnav.planners.apf import apf_plan
    from usvnav.planners.astar import grid_plan
    from usvnav.planners.fmm import fmm_plan

    if method == "time-optimal":
        plans: list[Any] = reference
    else:
        planner = {"fmm": fmm_plan, "astar": grid_plan, "apf": apf_plan}[method]
        plans = [planner(sm.grid, sc, margin=2) for sc in mission_set]
    sailed = _sail(sm, mission_set, [p.points if p.success else None for p in plans], sea)
    rows = []
    for sc, g, plan, ref, got in zip(mission_set, geodesic, plans, reference, sailed):
        t_star = ref.arrival_s if ref.success else float("nan")
        if got is None:  # the planner found no route
            row = _row(sm, method, sc, False, plan.collision, {}, g, plan.planning_s)
            row.update(arrival_s=float("nan"), t_star_s=t_star, time_ratio=float("nan"))
            rows.append(row)
            continue
        success, collision, arrival_s, path = got
        row = _row(sm, method, sc, success, collision, path_metrics(sm.grid, path) if success else {}, g,
                   plan.planning_s)  # fmt: skip
        row.update(arrival_s=arrival_s if success else float("nan"), t_star_s=t_star,
                   time_ratio=arrival_s / t_star if success and t_star > 0 else float("nan"))  # fmt: skip
        rows.append(row)
    return rows


def _sail(
    sm: SuiteMap, mission_set: list[Scenario], routes: list[Any], sea: Sea
) -> list[tuple[bool, bool, float, Any] | None]:
    """Sail each route (None: none) from its mission's start in the sea, one core per goal: (success,
    collision, arrival s, the poses sailed) per mission."""
    from usvnav.envs.single import SingleUSVConfig, SingleUSVCore
    from usvnav.planners.follow import follow_routes

    cfg = SingleUSVConfig(speed=sm.speed, vessel=sea.vessel, current=sea.current, wind=sea.wind)  # type: ignore[arg-type]
    out: list[tuple[bool, bool, float, Any] | None] = [None] * len(mission_set)
    by_goal: dict[tuple[float, float, float], list[int]] = {}
    for i, sc in enumerate(mission_set):
        if routes[i] is not None:
            by_goal.setdefault((*sc.goal, sc.goal_half), []).append(i)
    for (gx, gy, half), idx in by_goal.items():
        core = SingleUSVCore(sm.grid, len(idx), cfg, Scenario(mission_set[idx[0]].start, (gx, gy), half), False)
        core.reset(seed=0)
        for j, i in enumerate(idx):
            core.reset_envs(np.array([j]), start=mission_set[i].start)
        ro = follow_routes(core, [routes[i] for i in idx])
        for j, i in enumerate(idx):
            path = ro.paths[: ro.steps[j] + 1, j]
            out[i] = (bool(ro.success[j]), bool(ro.collision[j]), float(core.arrival_s[j]), path)
    return out


def _row(sm, method, sc, success, collision, m, geodesic, seconds):  # type: ignore[no-untyped-def]
    length = m.get("path_length_px", float("nan"))
    return {
        "map": sm.name,
        "method": method,
        "start": list(sc.start),
        "goal": list(sc.goal),
        "success": success,
        "collision": collision,
        "timeout": not success and not collision,
        "path_px": length,
        "geodesic_px": geodesic,
        "ratio": length / geodesic if success and geodesic > 0 else float("nan"),
        "min_clearance_px": m.get("min_clearance_px", float("nan")),
        "seconds": seconds,
    }


def _summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def rate(key: str) -> float:
        return float(np.mean([r[key] for r in rows])) if rows else float("nan")

    ratios = [r["ratio"] for r in rows if r["success"] and math.isfinite(r["ratio"])]
    clear = [r["min_clearance_px"] for r in rows if r["success"]]
    low, high = wilson_interval(sum(bool(r["success"]) for r in rows), len(rows))
    times = [r["time_ratio"] for r in rows if r["success"] and math.isfinite(r.get("time_ratio", math.nan))]
    sea = (
        {"median_time_ratio": float(np.median(times)) if times else float("nan")}
        if any("t_star_s" in r for r in rows)
        else {}
    )
    return {
        **sea,
        "missions": len(rows),
        "success": rate("success"),
        "success_ci95": [low, high],
        "collision": rate("collision"),
        "timeout": rate("timeout"),
        "median_ratio": float(np.median(ratios)) if ratios else float("nan"),
        "median_clearance_px": float(np.median(clear)) if clear else float("nan"),
        "median_seconds": float(np.median([r["seconds"] for r in rows])) if rows else float("nan"),
    }


def _table(
    suite: str,
    n: int,
    seed: int,
    summary: dict[str, Any],
    per_map: dict[str, dict[str, Any]] | None = None,
    sea: Sea | None = None,
) -> str:
    where = (
        f", {sea.vessel} in {sea.current or 'calm water'}" + (f", wind {sea.wind}" if sea.wind else "") if sea else ""
    )
    sailed = " sailed" if sea else ""
    lines = [
        f"# usvnav bench {suite} (n = {n}, seed {seed}{where})",
        "",
        measured_on(),
        "",
        f"| method | missions | arrived | 95% interval | collided | timed out | median{sailed} path / geodesic | "
        "median min clearance px | " + ("median arrival time / T* | " if sea else "") + "time |",
        "|---|---:|---:|---:|---:|---:|---:|---:|" + ("---:|" if sea else "") + "---:|",
    ]
    for method, s in summary.items():
        unit = "per vessel-step" if method.startswith("rl") else "per plan"
        low, high = s["success_ci95"]
        timed = f"{s['median_time_ratio']:.3f} | " if sea else ""
        lines.append(
            f"| {method} | {s['missions']} | {s['success']:.1%} | {low:.1%}-{high:.1%} | {s['collision']:.1%} | "
            f"{s['timeout']:.1%} | {s['median_ratio']:.3f} | {s['median_clearance_px']:.1f} | {timed}"
            f"{s['median_seconds'] * 1e6:,.0f} us {unit} |"
        )
    if per_map:
        methods = list(summary)
        lines += ["", "Arrived per map (Wilson 95% interval):", ""]
        lines += ["| map | missions | " + " | ".join(methods) + " |", "|---|---:|" + "---:|" * len(methods)]
        for name, by_method in per_map.items():
            cells = [
                f"{s['success']:.1%} ({s['success_ci95'][0]:.0%}-{s['success_ci95'][1]:.0%})"
                for s in by_method.values()
            ]
            lines.append(f"| {name} | {next(iter(by_method.values()))['missions']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
