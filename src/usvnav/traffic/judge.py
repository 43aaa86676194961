"""Judging an own vessel's timed route against the targets it met: per target the closest point of approach, the
encounter at first risk, the ship-domain intrusion and whether the manoeuvre complied with the rule that applies.

The route is the own vessel's positions at increasing times (a plan's ``path`` and ``t_s``), straight between
them; each target moves as :class:`usvnav.traffic.targets.Targets` says. Definitions (each a parameter of
:class:`Rules`):

* **risk** of collision exists at a time when, both keeping course and speed from then, the CPA would be closer
  than ``risk_dcpa`` within ``risk_tcpa_s`` (inclusive), the own course being the one sailed before that time
  (so a vessel that alters at once still met the risk); the encounter is classified at the first such time
  (:func:`usvnav.traffic.encounters.classify`), from that course and the target's;
* **the CPA** is the least distance over the whole route, exact on each straight segment (the target's velocity
  taken at the segment's start); the **domain** is a circle of ``domain_radius`` round the own vessel, intruded
  when the CPA is inside it;
* **compliance**, over the time from first risk to the CPA, with ``alteration`` the largest course change from
  the course at first risk (positive to starboard):
  - rule 14 (head-on): an alteration to starboard of at least ``apparent_deg`` (rule 8: large enough to be
    readily apparent), none to port beyond ``steady_deg``;
  - rule 16 (crossing, give way): an apparent alteration and passing astern of the target (at the CPA the own
    vessel lies abaft the target's beam: it did not cross ahead, rule 15);
  - rule 13 (overtaking): no intrusion of the domain;
  - rule 17 (stand on: crossing, or being overtaken): course kept within ``steady_deg`` until the time to the
    predicted CPA has fallen to ``stand_on_share`` of what it was at first risk: the give-way vessel has had that
    long to act, and from then on the stand-on vessel may act (rule 17 (a)(ii); (b) when it must).
  Every encounter also fails when the domain is intruded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from usvnav.traffic.encounters import Encounter, classify, closest_approach, relative_bearing_deg
from usvnav.traffic.targets import Targets, course_of

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Rules:
    """The judge's thresholds, in the route's length unit and seconds (metres on a map with a scale)."""

    domain_radius: float = 50.0
    """The ship domain: a circle round the own vessel (metres: four lengths of a 12 m USV)."""
    risk_dcpa: float = 200.0
    """A predicted CPA closer than this is a risk of collision."""
    risk_tcpa_s: float = 600.0
    """...when it comes within this time."""
    apparent_deg: float = 30.0
    """The least alteration of course readily apparent to the other vessel (rule 8 (b))."""
    steady_deg: float = 5.0
    """A course kept within this of the course at first risk is kept (rule 17 (a)(i))."""
    collision_radius: float = 12.0
    """Closer than this the hulls touch: a collision (metres: an Otter-size USV and a small target, half-lengths
    summed with room)."""
    stand_on_share: float = 0.5
    """A stand-on vessel keeps its course until the time to the CPA is down to this share of what it was at first
    risk; then it may manoeuvre (rule 17 (a)(ii)). A share, not a time, so it means the same at any speed."""

    def in_units(self, metres_per_unit: float) -> Rules:
        """These rules with their lengths in a unit of ``metres_per_unit`` metres (the map's px), times as they
        are."""
        from dataclasses import replace

        f = 1.0 / metres_per_unit
        return replace(self, domain_radius=self.domain_radius * f, risk_dcpa=self.risk_dcpa * f,
                       collision_radius=self.collision_radius * f)  # fmt: skip


@dataclass(frozen=True)
class EncounterReport:
    """One target against the route."""

    target: str
    cpa: float
    cpa_t_s: float
    intruded: bool
    encounter: Encounter | None
    """At first risk (None: no risk of collision arose)."""
    first_risk_t_s: float | None
    complies: bool | None
    """Whether the manoeuvre complied with the rule (None: no risk arose, no rule applied)."""
    why: str
    bearing_deg: float | None = None
    """At first risk: the target's relative bearing from the own vessel (deg clockwise from its bow)."""
    relative_course_deg: float | None = None
    """At first risk: the target's course less the own course (deg, [0, 360))."""
    collided: bool = False
    """Whether the CPA fell within ``Rules.collision_radius``: the hulls touched."""

    @property
    def rule(self) -> int | None:
        return None if self.encounter is None else self.encounter.rule


TIME_TOLERANCE = 1e-9
"""Relative tolerance of the risk window's end: a closest approach predicted at exactly ``risk_tcpa_s`` (the Imazu
situations' own layout) is a risk whichever way the last bit of its arithmetic rounds."""


def at_risk(dcpa: FloatArray, tcpa: FloatArray, rules: Rules) -> NDArray[np.bool_]:
    """Whether predicted closest approaches ``dcpa`` at ``tcpa`` are risks of collision: closer than
    ``rules.risk_dcpa``, ahead, and within ``rules.risk_tcpa_s`` (inclusive). The judge's test, and the planners'."""
    with np.errstate(invalid="ignore"):
        return (dcpa < rules.risk_dcpa) & (tcpa > 0) & (tcpa <= rules.risk_tcpa_s * (1.0 + TIME_TOLERANCE))


def courses_deg(xy: FloatArray) -> FloatArray:
    """(T - 1,) the true course of each straight segment of a route (T, 2)."""
    return course_of(np.diff(xy, axis=0))


def _segment_cpa(t: FloatArray, xy: FloatArray, p: FloatArray, v: FloatArray) -> tuple[float, float]:
    """The least distance over the route of a target at positions ``p`` (T, 2) moving at ``v`` (T, 2): exact on
    each segment (both straight at constant speed), and when."""
    dt = np.diff(t)
    own_v = np.diff(xy, axis=0) / dt[:, None]
    r0, w = p[:-1] - xy[:-1], v[:-1] - own_v
    ww = np.einsum("ij,ij->i", w, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(ww > 0, -np.einsum("ij,ij->i", r0, w) / ww, 0.0)
    s = np.clip(s, 0.0, dt)
    d = np.linalg.norm(r0 + w * s[:, None], axis=1)
    k = int(np.nanargmin(d))
    return float(d[k]), float(t[k] + s[k])


def judge(
    t_s: FloatArray, xy: FloatArray, targets: Targets, rules: Rules | None = None,
    initial_course_deg: float | None = None,
) -> list[EncounterReport]:  # fmt: skip
    """Every target's :class:`EncounterReport` against the route at times ``t_s`` (T,) and positions ``xy``
    (T, 2). Alterations count from the course sailed before the first risk: the previous segment's, or at the
    route's start ``initial_course_deg`` (the vessel's heading before it; None: the first segment's)."""
    rules = rules or Rules()
    t, xy = np.asarray(t_s, np.float64), np.asarray(xy, np.float64)
    if t.ndim != 1 or xy.shape != (t.size, 2) or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("a route to judge needs two or more positions at increasing times")
    course = courses_deg(xy)
    before = np.concatenate([[course[0] if initial_course_deg is None else initial_course_deg], course[:-1]])
    own_v = np.diff(xy, axis=0) / np.diff(t)[:, None]
    positions, velocities = targets.positions(t), targets.velocities(t)
    reports = []
    for k, ident in enumerate(targets.ids):
        cpa = _exact_cpa(t, xy, targets, k)
        at_cpa = (targets.positions(cpa[1])[k, 0], targets.velocities(cpa[1])[k, 0])
        reports.append(_report(ident, t, xy, course, before, own_v, positions[k], velocities[k], rules, cpa, at_cpa))
    return reports


def _exact_cpa(t: FloatArray, xy: FloatArray, targets: Targets, k: int) -> tuple[float, float]:
    """Target ``k``'s least distance over the route and when: on the route's times and the target's own rows'
    between them, so both move straight at constant speed on every piece (exact for a track too)."""
    rows = targets.rows[k][:, 0]
    tt = np.union1d(t, rows[(rows > t[0]) & (rows < t[-1])])
    own = np.stack([np.interp(tt, t, xy[:, 0]), np.interp(tt, t, xy[:, 1])], axis=1)
    p, v = targets.positions(tt)[k], targets.velocities(tt)[k]
    if not np.isfinite(p[:, 0]).any():
        return float("inf"), float("nan")
    return _segment_cpa(tt, own, p, v)


def _report(
    ident: str, t: FloatArray, xy: FloatArray, course: FloatArray, before: FloatArray, own_v: FloatArray,
    p: FloatArray, v: FloatArray, rules: Rules, cpa_at: tuple[float, float], at_cpa: tuple[FloatArray, FloatArray],
) -> EncounterReport:  # fmt: skip
    cpa, cpa_t = cpa_at
    intruded = cpa < rules.domain_radius
    # the risk as the vessel met it: its course before each decision (a vessel that acts at once still met one)
    heading = np.radians(before)
    held = np.linalg.norm(own_v, axis=1)[:, None] * np.stack([np.sin(heading), np.cos(heading)], axis=1)
    dcpa, tcpa = closest_approach(xy[:-1], held, p[:-1], v[:-1])
    risky = np.flatnonzero(at_risk(dcpa, tcpa, rules))
    if risky.size == 0:
        why = "the domain was intruded without a risk foreseen" if intruded else "no risk of collision arose"
        return EncounterReport(ident, cpa, cpa_t, intruded, None, None, None if not intruded else False, why,
                               collided=cpa < rules.collision_radius)  # fmt: skip
    i = int(risky[0])
    target_course = float(course_of(v[i]))
    encounter = classify(xy[i], before[i], p[i], target_course)
    assert isinstance(encounter, Encounter)
    after = (t[:-1] >= t[i]) & (t[:-1] < cpa_t)  # the segments sailed from first risk until the CPA
    turn = np.mod(course[after] - before[i] + 180.0, 360.0) - 180.0  # + to starboard
    complies, why = _complies(encounter, turn, tcpa[after], xy, t, cpa_t, at_cpa, rules)
    if intruded:
        complies, why = False, f"the domain ({rules.domain_radius:g}) was intruded: CPA {cpa:.1f}"
    bearing = float(relative_bearing_deg(xy[i], before[i], p[i]))
    return EncounterReport(ident, cpa, cpa_t, intruded, encounter, float(t[i]), complies, why, bearing,
                           float(np.mod(target_course - before[i], 360.0)), cpa < rules.collision_radius)  # fmt: skip


def _complies(
    encounter: Encounter, turn: FloatArray, tcpa: FloatArray, xy: FloatArray, t: FloatArray, cpa_t: float,
    at_cpa: tuple[FloatArray, FloatArray], rules: Rules,
) -> tuple[bool, str]:  # fmt: skip
    starboard, port = float(turn.max(initial=0.0)), float(-turn.min(initial=0.0))
    if encounter is Encounter.HEAD_ON:
        if port > rules.steady_deg:
            return False, f"head-on: altered {port:.0f} deg to port (rule 14: to starboard)"
        if starboard < rules.apparent_deg:
            return False, f"head-on: {starboard:.0f} deg to starboard, under the {rules.apparent_deg:g} deg apparent"
        return True, f"head-on: altered {starboard:.0f} deg to starboard"
    if encounter is Encounter.CROSSING_GIVE_WAY:
        if max(starboard, port) < rules.apparent_deg:
            return False, f"give-way: largest alteration {max(starboard, port):.0f} deg, not apparent (rule 8)"
        own = np.array([np.interp(cpa_t, t, xy[:, 0]), np.interp(cpa_t, t, xy[:, 1])])
        target, target_course = at_cpa[0], float(course_of(at_cpa[1]))
        abaft = 90.0 <= float(relative_bearing_deg(target, target_course, own)) <= 270.0
        if not abaft:
            return False, "give-way: crossed ahead of the target (rule 15)"
        return True, "give-way: an apparent alteration, passing astern"
    if encounter is Encounter.OVERTAKING:
        return True, "overtaking: kept clear of the domain"
    late = np.flatnonzero(tcpa <= rules.stand_on_share * tcpa[0]) if tcpa.size else np.zeros(0, np.int64)
    early = np.abs(turn[: late[0] if late.size else turn.size])
    if early.size and float(early.max()) > rules.steady_deg:
        altered = float(early.max())
        return False, f"stand-on: altered {altered:.0f} deg before it could judge the give-way vessel (rule 17)"
    return True, "stand-on: kept course until it could judge the give-way vessel"
