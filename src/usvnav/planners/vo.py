"""A velocity-obstacle planner with COLREG constraints (after Kuwata et al. 2014), on open water: the baseline the
traffic benchmarks set the learned policy against.

Every ``dt`` seconds the own vessel picks, among the courses within ``max_turn_deg`` of its own (every
``step_deg``) at its speed or slower (``speeds``), the one nearest the course aimed at (slowing costs
``slow_cost_deg``) that is outside every target's velocity obstacle: the velocities whose closest approach, the
target keeping course and speed, would come closer than ``rules.domain_radius`` times ``margin`` within
``horizon_s``. The rules constrain the choice:

* against a target met head-on or crossing from starboard (the own vessel gives way, rules 14 and 16), a velocity
  must also pass it port to port: the target on the own port side at the closest approach (so never across its
  bow);
* against a target the own vessel stands on for (rule 17), its velocity obstacle counts only once the time to the
  closest approach is down to ``rules.stand_on_share`` of what it was at first risk: until then the own vessel
  keeps its course;
* where nothing is free, the velocity whose closest approach is the largest.

Targets are those of :class:`usvnav.traffic.targets.Targets`; the encounters are classified as
:func:`usvnav.traffic.encounters.classify` does, each step afresh. No land: the harbour version sails on a map's
raster as the other planners do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from usvnav.traffic.encounters import Encounter, classify, closest_approach
from usvnav.traffic.judge import TIME_TOLERANCE, Rules
from usvnav.traffic.targets import Targets, course_of, velocity

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class VOConfig:
    """The planner's settings (lengths in the route's unit, times in seconds)."""

    dt: float = 5.0
    """Seconds between decisions (and between the route's points)."""
    horizon_s: float = 300.0
    """How far ahead a velocity obstacle looks."""
    margin: float = 1.5
    """The obstacle's radius over the ship domain's: room for the turns between decisions."""
    max_turn_deg: float = 30.0
    """The largest course change in one decision."""
    step_deg: float = 5.0
    """Spacing of the candidate courses."""
    goal_radius: float = 50.0
    """Arrived within this of the goal."""
    speeds: tuple[float, ...] = (1.0, 0.75, 0.5, 0.25)
    """The speeds tried, as fractions of the vessel's: slowing lets a target alongside draw ahead."""
    slow_cost_deg: float = 30.0
    """What slowing to a stop costs in the choice, in degrees of course away from the one aimed at."""


def _free(
    p: FloatArray, u: FloatArray, targets_p: FloatArray, targets_v: FloatArray, roles: list[Encounter],
    radius: float, horizon: float, stand_on_until: FloatArray,
) -> tuple[NDArray[np.bool_], FloatArray]:  # fmt: skip
    """For candidate velocities ``u`` (C, 2): which are outside every velocity obstacle (with the rules' sides),
    and each one's least CPA over the targets."""
    free = np.ones(len(u), bool)
    least = np.full(len(u), np.inf)
    for pj, vj, role, until in zip(targets_p, targets_v, roles, stand_on_until, strict=True):
        r, w = pj - p, vj[None, :] - u  # the target relative to the own vessel, and its relative velocity
        ww = np.einsum("ij,ij->i", w, w)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(ww > 1e-12, -(w @ r) / ww, 0.0)
        t = np.clip(t, 0.0, horizon)
        at_cpa = r[None, :] + w * t[:, None]
        d = np.linalg.norm(at_cpa, axis=1)
        least = np.minimum(least, d)
        hit = d < radius
        if role is Encounter.CROSSING_STAND_ON or role is Encounter.OVERTAKEN:
            hit &= t < until  # stand on until the give-way vessel's action can be judged
        if role in (Encounter.HEAD_ON, Encounter.CROSSING_GIVE_WAY):
            port = u[:, 0] * at_cpa[:, 1] - u[:, 1] * at_cpa[:, 0] > 0  # the target to port at the CPA
            hit |= (~port) & (d < 4 * radius) & (t > 0)
        free &= ~hit
    return free, least


def _risk(p: FloatArray, u: FloatArray, tp: FloatArray, tv: FloatArray, dcpa: float, horizon: float) -> FloatArray:
    """Each target's time to its closest approach for the own velocity ``u``, NaN where that approach is no risk
    (not under ``dcpa`` ahead within ``horizon``)."""
    d, t = closest_approach(p, u, tp, tv)
    return np.where((d < dcpa) & (t > 0) & (t <= horizon * (1.0 + TIME_TOLERANCE)), t, np.nan)


def vo_route(
    start: tuple[float, float], course_deg: float, speed: float, goal: tuple[float, float], targets: Targets,
    rules: Rules | None = None, config: VOConfig | None = None, t_max: float | None = None,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The planner's route from ``start`` on ``course_deg`` at ``speed`` to ``goal``: ``(t_s, xy)`` every ``dt``
    seconds until it arrives (or ``t_max``, by default three times the straight passage).

    Each target's role is fixed when it first becomes a risk (as :func:`usvnav.traffic.judge.judge` classifies
    it). While a target it gives way to (head-on, crossing from starboard) is not yet clear, the course aimed at
    is the course of that moment plus an apparent alteration to starboard (``rules.apparent_deg``, rule 8); while
    one it stands on for is a risk and the give-way vessel still has time to act, the course is held; otherwise
    it aims at the goal. A target is clear once sailing for the goal would pass it outside the velocity
    obstacle."""
    rules, cfg = rules or Rules(), config or VOConfig()
    p, g = np.array(start, np.float64), np.array(goal, np.float64)
    t_max = t_max if t_max is not None else 3.0 * float(np.linalg.norm(g - p)) / speed
    offsets = np.arange(-cfg.max_turn_deg, cfg.max_turn_deg + 1e-9, cfg.step_deg)
    radius = rules.domain_radius * cfg.margin
    course, t = float(course_deg), 0.0
    roles: dict[int, Encounter] = {}
    until: dict[int, float] = {}  # stand-on targets -> the time to CPA from which the own vessel may act
    commit: dict[int, float] = {}  # give-way targets not yet clear -> the course to hold
    times, xy = [0.0], [p.copy()]
    while t < t_max and np.linalg.norm(g - p) > cfg.goal_radius:
        tp, tv = targets.positions(t)[:, 0], targets.velocities(t)[:, 0]
        on = np.isfinite(tp[:, 0])
        tcourse = course_of(tv)
        now = _risk(p, velocity(course, speed), tp, tv, rules.risk_dcpa, rules.risk_tcpa_s)
        for j in np.flatnonzero(on & np.isfinite(now)):
            if int(j) not in roles:
                roles[int(j)] = classify(p, course, tp[j], tcourse[j])  # type: ignore[assignment]
                until[int(j)] = rules.stand_on_share * float(now[j])
                if roles[int(j)] in (Encounter.HEAD_ON, Encounter.CROSSING_GIVE_WAY):
                    commit[int(j)] = float(np.mod(course + 1.1 * rules.apparent_deg, 360.0))
        to_goal = float(course_of(g - p))
        homing = _risk(p, velocity(to_goal, speed), tp, tv, max(rules.risk_dcpa, 2 * radius), rules.risk_tcpa_s)
        for j in list(commit):
            if not np.isfinite(homing[j]):
                del commit[j]  # clear: the goal's course passes it outside the obstacle
        holding = any(
            roles[j] in (Encounter.CROSSING_STAND_ON, Encounter.OVERTAKEN) and now[j] > until[j] for j in roles
        )  # fmt: skip (a NaN time, no risk, compares false)
        wanted = next(iter(commit.values())) if commit else (course if holding else to_goal)
        role_list = [roles.get(int(j), Encounter.OVERTAKING) for j in np.flatnonzero(on)]
        turns, fractions = (a.ravel() for a in np.meshgrid(offsets, np.asarray(cfg.speeds, np.float64)))
        candidates = np.mod(course + turns, 360.0)
        u = velocity(candidates, speed * fractions)
        stand_on_until = np.array([until.get(int(j), np.inf) for j in np.flatnonzero(on)])
        free, least = _free(p, u, tp[on], tv[on], role_list, radius, cfg.horizon_s, stand_on_until)
        gap = np.abs(np.mod(candidates - wanted + 180.0, 360.0) - 180.0)
        cost = gap + cfg.slow_cost_deg * (1.0 - fractions) - 1e-3 * turns  # ties: to starboard
        cost = np.where(free, cost, np.inf)
        k = int(np.argmin(cost)) if np.isfinite(cost).any() else int(np.argmax(least))
        course = float(candidates[k])
        p = p + u[k] * cfg.dt
        t += cfg.dt
        times.append(t)
        xy.append(p.copy())
    return np.array(times), np.array(xy)
