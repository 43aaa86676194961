"""Missions in a current (issue 16): the time-optimal plan, calm-water plans sailed in the current, a learned policy.

Draws ``--missions`` missions on a map: a start at a random water cell of ``--region`` (at least 30 px from land
and the map's edge, connected to the goal; random heading) and a departure time uniform over the M2 tidal
cycle, all to the map's goal area. For each, in the same physics (``--vessel``, ``--current``, the exact
collision test on the track sailed, the scenario's step length):

* ``time-optimal``: :func:`usvnav.planners.time_optimal_plan` for that start and departure (its arrival time is
  the reference ``T*``), then sailed by the pure-pursuit autopilot (:func:`usvnav.planners.follow_routes`);
* ``calm time-optimal``: the same planner told the water is calm, sailed in the current;
* ``calm fmm``: the fast-marching path (calm water), sailed in the current;
* ``learned`` (with ``--run RUN``): the run's greedy policy from the same start and departure; with
  ``--lookahead H`` also that policy under the rollout algorithm of :func:`usvnav.training.rollout.greedy_paths` (each
  move tried on a branch of the env, current and tide included, and followed greedily for H - 1 steps).

Reports per method the share that arrives collision-free (Wilson 95% interval) and the median (IQR) of the arrival
time over ``T*`` among the arrivals.

    python benchmarks/sea_missions.py --map portsmouth --current tidal:2.5,ebb --region "y<110" --missions 100
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.machine import cpu_model

MARGIN_PX = 30
"""Starts lie at least this far from land and the map's edge (three 10 px steps: room to turn round)."""


def draw_missions(grid: Any, n: int, seed: int, region: str) -> list[tuple[float, float, float, float]]:
    """``n`` (x, y, heading, departure s) on ``grid`` (see the module docstring)."""
    from usvnav.maps.geometry import start_pool
    from usvnav.sea.currents import M2_PERIOD_S

    sc = grid.scenario
    pool, _ = start_pool(grid.occ, sc.start[:2], sc.goal, MARGIN_PX)
    h, w = grid.occ.shape
    edge = np.zeros_like(pool)
    edge[MARGIN_PX : h - MARGIN_PX, MARGIN_PX : w - MARGIN_PX] = True
    pool &= edge  # the map's edge is land to the vessel too
    iy, ix = np.nonzero(pool)
    keep = eval(region, {}, {"x": ix + 0.5, "y": iy + 0.5, "np": np})  # noqa: S307 - a benchmark's own flag
    iy, ix = iy[keep], ix[keep]
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, ix.size, n)
    x, y = ix[pick] + rng.random(n), iy[pick] + rng.random(n)
    phi = rng.uniform(-math.pi, math.pi, n)
    t0 = rng.uniform(0.0, M2_PERIOD_S, n)
    return [(float(a), float(b), float(c), float(d)) for a, b, c, d in zip(x, y, phi, t0)]


def _core(grid: Any, cfg: Any, missions: list[tuple[float, float, float, float]]) -> Any:
    from usvnav.envs.single import SingleUSVCore

    core = SingleUSVCore(grid, len(missions), cfg, autoreset=False)
    core.reset(seed=0)
    for i, (x, y, phi, t0) in enumerate(missions):
        core.reset_envs(np.array([i]), start=(x, y, phi))
        core.t[i] = t0
    return core


def _arrivals(core: Any, ro: Any, missions: list[tuple[float, float, float, float]]) -> np.ndarray:
    t0 = np.array([m[3] for m in missions])
    return np.where(ro.success, core.arrival_s - t0, np.nan)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from dataclasses import replace

    from usvnav.envs.single import SingleUSVConfig
    from usvnav.maps import Scenario, load_map
    from usvnav.planners.fmm import fmm_plan
    from usvnav.planners.follow import follow_routes
    from usvnav.planners.time_optimal import time_optimal_plan
    from usvnav.sea.currents import parse_current

    grid = load_map(args.map)
    missions = draw_missions(grid, args.missions, args.seed, args.region)
    cfg = SingleUSVConfig(speed=args.speed, max_steps=args.max_steps, vessel=args.vessel, current=args.current)
    field = parse_current(args.current, grid)
    speed = {"paper": 3.0, "otter": 3.0}[args.vessel]
    sc = grid.scenario
    tick = time.perf_counter()
    plans, calm, fmm = [], [], []
    for x, y, phi, t0 in missions:
        mission = Scenario((x, y, phi), sc.goal, sc.goal_half)
        plans.append(time_optimal_plan(grid, mission, field, speed, t0))
        calm.append(time_optimal_plan(grid, mission, None, speed, t0))
        fmm.append(fmm_plan(grid, mission))
    planning_s = time.perf_counter() - tick
    t_star = np.array([p.arrival_s - m[3] for p, m in zip(plans, missions)])
    rows: dict[str, dict[str, Any]] = {}

    def record(name: str, arrivals: np.ndarray) -> None:
        from usvnav.stats import wilson_interval

        ok = np.isfinite(arrivals)
        ratio = arrivals[ok] / t_star[ok]
        lo, hi = wilson_interval(int(ok.sum()), ok.size)
        rows[name] = {
            "arrived": int(ok.sum()),
            "missions": int(ok.size),
            "arrived_ci95": [lo, hi],
            "ratio_median": float(np.median(ratio)) if ratio.size else None,
            "ratio_iqr": [float(np.percentile(ratio, 25)), float(np.percentile(ratio, 75))] if ratio.size else None,
            "arrival_min_median": float(np.median(arrivals[ok]) / 60.0) if ok.any() else None,
        }

    planned = np.array([p.success for p in plans])
    record("time-optimal (plan)", np.where(planned, t_star, np.nan))
    for name, routes in (("time-optimal", plans), ("calm time-optimal", calm), ("calm fmm", fmm)):
        core = _core(grid, cfg, missions)
        ro = follow_routes(core, [p.points for p in routes])
        record(name, _arrivals(core, ro, missions))
    if args.run:
        from usvnav.training import runs
        from usvnav.training.rollout import greedy_paths

        rcfg = runs.load_config(args.run)
        env = replace(rcfg.env, random_time=False, random_start=False)
        core = _core(grid, env, missions)
        agent = runs.load_policy(args.run, rcfg)
        ro = greedy_paths(core, agent)
        record(f"learned ({Path(args.run).name})", _arrivals(core, ro, missions))
        if args.lookahead:
            core = _core(grid, env, missions)
            ro = greedy_paths(core, agent, lookahead=args.lookahead)
            record(f"learned + {args.lookahead}-step lookahead", _arrivals(core, ro, missions))
    return {
        "map": args.map,
        "current": args.current,
        "vessel": args.vessel,
        "region": args.region,
        "missions": args.missions,
        "seed": args.seed,
        "step_px": args.speed,
        "planning_s": planning_s,
        "rows": rows,
    }


def markdown(result: dict[str, Any]) -> str:
    lines = [
        f"{result['map']}, {result['vessel']}, current {result['current']}, {result['missions']} missions from "
        f"{result['region']} (seed {result['seed']}), departures uniform over the M2 cycle, {result['step_px']:g} px "
        "steps; ratio = arrival time / the time-optimal plan's",
        "",
        "| method | arrived | 95% CI | arrival / T* median (IQR) | median arrival min |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, r in result["rows"].items():
        ci = f"{100 * r['arrived_ci95'][0]:.0f}-{100 * r['arrived_ci95'][1]:.0f}%"
        ratio = (
            f"{r['ratio_median']:.3f} ({r['ratio_iqr'][0]:.3f}-{r['ratio_iqr'][1]:.3f})" if r["ratio_median"] else "-"
        )
        minutes = f"{r['arrival_min_median']:.1f}" if r["arrival_min_median"] else "-"
        lines.append(f"| {name} | {r['arrived']}/{r['missions']} | {ci} | {ratio} | {minutes} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="portsmouth")
    ap.add_argument("--current", default="tidal:2.5,ebb")
    ap.add_argument("--vessel", default="otter", choices=["paper", "otter"])
    ap.add_argument("--region", default="y < 110", help="numpy expression in x, y (px) selecting start cells")
    ap.add_argument("--missions", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speed", type=float, default=20.0, help="step length (px)")
    ap.add_argument("--max-steps", type=int, default=150)
    ap.add_argument("--run", help="a trained single-USV run to sail the same missions")
    ap.add_argument("--lookahead", type=int, default=0, help="also the learned policy with this lookahead (steps)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--md", type=Path)
    args = ap.parse_args()
    result = {**run(args), "cpu": cpu_model()}  # the CPU of planning_s
    text = markdown(result)
    print(text)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    if args.md:
        args.md.write_text(text)


if __name__ == "__main__":
    main()
