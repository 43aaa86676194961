"""``usvnav bench traffic``: harbour missions of ``bench harbours`` shared with 2-8 targets that cross the own
route, of every behaviour (:mod:`usvnav.traffic.behaviours`: keeping course and speed, following a track, giving
way by the rules).

Per mission, the generalist's route on empty water (the plain lookahead) is planned first; each target is then
laid to cross that route at a random point of it, at the time the own vessel would be there, at 1.5 to 6 m/s,
on a course whose whole passage is on water (a track bends once on the way). Two methods sail it:

* ``rl``: the generalist with the traffic lookahead (:mod:`usvnav.planners.rl_traffic`), told of each target what
  AIS would tell, its position and velocity at each decision;
* ``rl-blind``: the route planned on empty water, sailed unchanged (what the traffic costs a planner that does
  not see it; targets that give way still answer it).

Each route is judged target by target (:func:`usvnav.traffic.judge.judge`) against what the targets did.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.maps.geometry import CollisionRaster
from usvnav.maps.grid import OccupancyGrid, Scenario
from usvnav.traffic.behaviours import BEHAVIOURS, FOLLOWS_TRACK, Behaving, TrafficSim
from usvnav.traffic.judge import Rules, judge
from usvnav.traffic.report import encounter_json
from usvnav.traffic.targets import course_of, heading_to_course, velocity

TRAFFIC_METHODS = ("rl", "rl-blind")


@dataclass(frozen=True)
class TrafficBenchSettings:
    """The bench's draws and the own vessel (metres, seconds)."""

    own_speed_mps: float = 3.0
    """The own vessel's speed over the ground (the Otter's)."""
    targets: tuple[int, int] = (2, 8)
    """Targets per mission: least and most."""
    target_speed_mps: tuple[float, float] = (1.5, 6.0)
    spawn_s: tuple[float, float] = (300.0, 900.0)
    """How long before the crossing a target appears."""
    least_spawn_m: float = 800.0
    """A target appears at least this far from the own vessel."""
    rules: Rules = Rules()


def _on_water(raster: CollisionRaster, a: np.ndarray, b: np.ndarray, w: int, h: int) -> bool:
    """Whether the segment ``a``-``b`` (px) is on water where it is on the chart, and ``a`` is on the chart."""
    from usvnav.traffic.files import clip_to_chart

    if not (0 <= a[0] < w and 0 <= a[1] < h):
        return False
    part = clip_to_chart(a, b, w, h)
    if part is None:
        return True
    (x0, y0), (x1, y1) = part
    return not bool(raster.move_checks(*(np.array([c]) for c in (x0, y0, x1, y1)))[0][0])


def _one_target(
    rng: np.random.Generator, grid: OccupancyGrid, raster: CollisionRaster, route: tuple[np.ndarray, np.ndarray],
    ident: str, behaviour: str, s: TrafficBenchSettings,
) -> Behaving | None:  # fmt: skip
    """A target of ``behaviour`` crossing the own ``route`` (``(t_s, xy_px)``), or None after 40 draws."""
    t, xy = route
    mpp = grid.metres_per_px
    for _ in range(40):
        tc = rng.uniform(0.15, 0.85) * float(t[-1])
        end = tc + max(s.spawn_s[1], 1.5 * (float(t[-1]) - tc))  # it goes on past the own route's end, then stops
        p = np.array([np.interp(tc, t, xy[:, 0]), np.interp(tc, t, xy[:, 1])])
        speed = rng.uniform(*s.target_speed_mps) / mpp
        v = velocity(rng.uniform(0.0, 360.0), speed)
        spawn = max(0.0, tc - rng.uniform(*s.spawn_s))
        a = p - v * (tc - spawn)
        own = np.array([np.interp(spawn, t, xy[:, 0]), np.interp(spawn, t, xy[:, 1])])
        if np.hypot(*(a - own)) * mpp < s.least_spawn_m:
            continue
        if behaviour == FOLLOWS_TRACK:
            v2 = velocity(float(course_of(v)) + rng.choice([-1, 1]) * rng.uniform(20.0, 60.0), speed)
            b = p + v2 * (end - tc)
            if _on_water(raster, a, p, grid.width, grid.height) and _on_water(raster, p, b, grid.width, grid.height):
                return Behaving(ident, behaviour, np.array([[spawn, *a, *v], [tc, *p, *v2], [end, *b, 0.0, 0.0]]))
            continue
        b = p + v * (end - tc)
        if _on_water(raster, a, b, grid.width, grid.height):
            return Behaving(ident, behaviour, np.array([[spawn, *a, *v], [end, *b, 0.0, 0.0]]))
    return None


def draw_traffic(
    rng: np.random.Generator, grid: OccupancyGrid, route: tuple[np.ndarray, np.ndarray], s: TrafficBenchSettings,
) -> list[Behaving]:  # fmt: skip
    """2-8 targets of every behaviour crossing the own ``route``."""
    raster = CollisionRaster.build(grid, 0)
    out = []
    for k in range(int(rng.integers(s.targets[0], s.targets[1] + 1))):
        behaviour = BEHAVIOURS[int(rng.integers(len(BEHAVIOURS)))]
        b = _one_target(rng, grid, raster, route, f"T{k + 1}", behaviour, s)
        if b is not None:
            out.append(b)
    return out


def _sail_blind(sim: TrafficSim, t: np.ndarray, xy: np.ndarray) -> None:
    """The targets that give way, answering a route sailed as planned."""
    for k in range(len(t) - 1):
        sim.step(float(t[k]), float(t[k + 1]), xy[k], (xy[k + 1] - xy[k]) / (t[k + 1] - t[k]))


def _judged(method: str, arrived: bool, t: np.ndarray, path: np.ndarray, sim: TrafficSim, grid: OccupancyGrid,
            s: TrafficBenchSettings, empty_s: float) -> dict[str, Any]:  # fmt: skip
    mpp = grid.metres_per_px
    done = sim.realized()
    reports = judge(t, path[:, :2] * mpp, done.scaled(mpp), s.rules, float(heading_to_course(path[0, 2])))
    behaviour = {b.ident: b.behaviour for b in sim.targets}
    encounters = [{**encounter_json(r), "behaviour": behaviour[r.target]} for r in reports]
    return {"method": method, "arrived": arrived, "time_s": float(t[-1]),
            "time_lost": float(t[-1] / empty_s - 1.0) if arrived else None, "encounters": encounters}  # fmt: skip


def bench_mission(agent: Any, grid: OccupancyGrid, mission: Scenario, speed_px: float, seed: int,
                  methods: list[str], s: TrafficBenchSettings) -> list[dict[str, Any]]:  # fmt: skip
    """One mission among its traffic, every method: a result each."""
    from usvnav.planners import LOOKAHEAD
    from usvnav.planners.rl import Traffic, plan_missions

    mpp = grid.metres_per_px
    dt = speed_px * mpp / s.own_speed_mps
    ro, _ = plan_missions(agent, agent.config, grid, [mission], speed_px, LOOKAHEAD)
    n = int(ro.steps[0])
    empty = (np.arange(n + 1) * dt, ro.paths[: n + 1, 0])
    rng = np.random.default_rng(seed)
    behaving = draw_traffic(rng, grid, (empty[0], empty[1][:, :2]), s)
    rules_px = s.rules.in_units(mpp)
    out = []
    for method in methods:
        sim = TrafficSim([Behaving(b.ident, b.behaviour, b.rows.copy()) for b in behaving],
                         CollisionRaster.build(grid, 0), rules_px)  # fmt: skip
        if method == "rl-blind":
            _sail_blind(sim, empty[0], empty[1][:, :2])
            out.append(_judged(method, bool(ro.success[0]), *empty, sim, grid, s, float(empty[0][-1])))
            continue
        traffic = Traffic(sim, s.own_speed_mps / mpp, rules_px)
        tr, _ = plan_missions(agent, agent.config, grid, [mission], speed_px, LOOKAHEAD, 0.0, traffic)
        k = int(tr.steps[0])
        out.append(_judged(method, bool(tr.success[0]), np.arange(k + 1) * dt, tr.paths[: k + 1, 0], sim, grid, s,
                           float(empty[0][-1])))  # fmt: skip
    for r in out:
        r["targets"] = len(behaving)
    return out


def traffic_bench(n: int, methods: list[str], policy: Any = None, seed: int = 0,
                  settings: TrafficBenchSettings | None = None, progress: Any = None) -> dict[str, Any]:  # fmt: skip
    """``n`` missions over the five harbour presets (as ``bench harbours`` draws them), every method."""
    from usvnav.experiments.bench import missions, suite_maps
    from usvnav.training.runs import load_generalist

    s = settings or TrafficBenchSettings()
    agent = load_generalist(policy)
    maps = suite_maps("harbours")
    rows = []
    for i, sm in enumerate(maps):
        count = n // len(maps) + (1 if i < n % len(maps) else 0)
        if count == 0:
            continue
        for j, mission in enumerate(missions(sm.grid, count, seed, sm.speed)):
            for r in bench_mission(agent, sm.grid, mission, sm.speed, seed * 100_003 + i * 10_007 + j, methods, s):
                rows.append({"map": sm.name, "mission": j, **r})
            if progress is not None:
                progress(len(rows) // len(methods), n)
    return {"settings": {"n": n, "seed": seed, **_settings_json(s)}, "rows": rows, "summary": summarise(rows, methods)}


def _settings_json(s: TrafficBenchSettings) -> dict[str, Any]:
    from dataclasses import asdict

    return asdict(s)


def summarise(rows: list[dict[str, Any]], methods: list[str]) -> dict[str, Any]:
    """Per method: missions, arrivals, missions with a collision or a domain intrusion, targets met and their
    verdicts by behaviour, the median time lost."""
    out = {}
    for method in methods:
        mine = [r for r in rows if r["method"] == method]
        enc = [e for r in mine for e in r["encounters"]]
        by = {b: {"targets": 0, "collisions": 0, "domain_intrusions": 0, "rules_kept": 0, "rules_judged": 0}
              for b in BEHAVIOURS}  # fmt: skip
        for e in enc:
            d = by[e["behaviour"]]
            d["targets"] += 1
            d["collisions"] += e["collision"]
            d["domain_intrusions"] += e["domain_intruded"]
            d["rules_kept"] += e["complies"] is True
            d["rules_judged"] += e["complies"] is not None
        lost = [r["time_lost"] for r in mine if r["time_lost"] is not None]
        out[method] = {
            "missions": len(mine),
            "arrived": sum(r["arrived"] for r in mine),
            "missions_with_collision": sum(any(e["collision"] for e in r["encounters"]) for r in mine),
            "missions_with_intrusion": sum(any(e["domain_intruded"] for e in r["encounters"]) for r in mine),
            "targets": len(enc),
            "by_behaviour": by,
            "median_time_lost": float(np.median(lost)) if lost else None,
        }
    return out


def traffic_table(result: dict[str, Any]) -> str:
    """RESULTS.md: per method the totals, then by behaviour."""
    from usvnav.machine import measured_on

    s = result["settings"]
    lines = [
        f"# Harbour traffic: {s['n']} missions (seed {s['seed']}), {s['targets'][0]}-{s['targets'][1]} targets each",
        "",
        f"Own speed {s['own_speed_mps']:g} m/s; targets {s['target_speed_mps'][0]:g}-{s['target_speed_mps'][1]:g} "
        f"m/s crossing the own empty-water route; ship domain {s['rules']['domain_radius']:g} m, collision within "
        f"{s['rules']['collision_radius']:g} m. {measured_on()}",
        "",
        "| method | missions | arrived | with a collision | with a domain intrusion | targets | median time lost |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for method, m in result["summary"].items():
        lost = "n/a" if m["median_time_lost"] is None else f"{100 * m['median_time_lost']:.1f}%"
        share = 100 * m["arrived"] / max(m["missions"], 1)
        lines.append(f"| {method} | {m['missions']} | {m['arrived']} ({share:.1f}%) | {m['missions_with_collision']} "
                     f"| {m['missions_with_intrusion']} | {m['targets']} | {lost} |")  # fmt: skip
    lines += ["", "| method | behaviour | targets | collisions | domain intrusions | rules kept / judged |",
              "|---|---|---:|---:|---:|---:|"]  # fmt: skip
    for method, m in result["summary"].items():
        for b, d in m["by_behaviour"].items():
            lines.append(f"| {method} | {b} | {d['targets']} | {d['collisions']} | {d['domain_intrusions']} | "
                         f"{d['rules_kept']} / {d['rules_judged']} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def run_traffic_bench(
    out: Path, n: int, methods: list[str], policy: Any = None, seed: int = 0,
    settings: TrafficBenchSettings | None = None, progress: Any = None,
) -> dict[str, Any]:  # fmt: skip
    """``usvnav bench traffic``: results.json and RESULTS.md in ``out``."""
    from usvnav.io import atomic_write_files, json_bytes

    result = traffic_bench(n, methods, policy, seed, settings, progress)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_files({out / "results.json": json_bytes(result), out / "RESULTS.md": traffic_table(result).encode()})
    return result
