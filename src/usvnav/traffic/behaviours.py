"""Targets with a behaviour, simulated one own step at a time beside the own vessel: one that keeps its course and
speed, one that follows a track, and one that keeps the rules (it gives way when rules 13-16 say it must: an
alteration of ``turn_deg`` to starboard, or stopping where that would take it onto land, held until the own
vessel is past, then its course again).

:class:`TrafficSim` is a :class:`usvnav.planners.rl_traffic.TargetWorld`: what it tells the lookahead of a target
at a time is what AIS would, its position and velocity then (the lookahead holds them constant); what the targets
did is :meth:`TrafficSim.realized`, the judge's input. Lengths in px, times in s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from usvnav.maps.geometry import CollisionRaster
from usvnav.traffic.encounters import classify, closest_approach
from usvnav.traffic.judge import Rules, at_risk
from usvnav.traffic.targets import Targets, course_of, velocity

FloatArray = NDArray[np.float64]
KEEPS_COURSE, FOLLOWS_TRACK, GIVES_WAY = "keeps course", "follows a track", "gives way"
BEHAVIOURS = (KEEPS_COURSE, FOLLOWS_TRACK, GIVES_WAY)


@dataclass
class Behaving:
    """One target: its id, behaviour and rows ``(t_s, x, y, vx, vy)`` (a :class:`Targets` row array): the course
    it sails, or for one that gives way the course it would sail if the own vessel did not meet it (its velocity
    from each row's time on; positions after the first are what it then starts from)."""

    ident: str
    behaviour: str
    rows: FloatArray
    altered: bool = False
    history: list[FloatArray] = field(default_factory=list)


class TrafficSim:
    """Targets with behaviours on a map (``raster``: its collision test), judged by ``rules`` (px)."""

    def __init__(self, targets: list[Behaving], raster: CollisionRaster, rules: Rules, turn_deg: float = 40.0):
        self.targets, self.raster, self.rules, self.turn_deg = targets, raster, rules, turn_deg
        for b in targets:
            if b.behaviour == GIVES_WAY:
                b.history = [b.rows[0].copy()]

    def _state(self, b: Behaving) -> FloatArray:
        return b.history[-1] if b.behaviour == GIVES_WAY else b.rows[0]

    def forecast(self, t_s: float) -> Targets:
        """Every target as AIS reports it at ``t_s``: its position and velocity then, from then on (a target not
        yet on the water: its first row)."""
        now = self.realized()
        pos, vel = now.positions(t_s)[:, 0], now.velocities(t_s)[:, 0]
        rows = []
        for k, b in enumerate(self.targets):
            on = np.isfinite(pos[k, 0])
            rows.append(np.array([[t_s, *pos[k], *vel[k]]]) if on else b.rows[:1].copy())
        return Targets(tuple(b.ident for b in self.targets), tuple(rows))

    def step(self, t0_s: float, t1_s: float, own_xy: FloatArray, own_v: FloatArray) -> None:
        """Move the targets that give way from ``t0_s`` to ``t1_s``, the own vessel at ``own_xy`` moving at
        ``own_v`` (px/s) then."""
        for b in self.targets:
            last = b.history[-1] if b.behaviour == GIVES_WAY else None
            if last is None or t0_s < last[0]:
                continue
            p = last[1:3] + last[3:5] * (t0_s - last[0])
            base = b.rows[max(int(np.searchsorted(b.rows[:, 0], t0_s, side="right")) - 1, 0), 3:5]  # its plan then
            d, tc = closest_approach(p, self._velocity(b, base), own_xy, own_v)
            if not b.altered and bool(at_risk(d, tc, self.rules)):
                role = classify(p, float(course_of(base)), own_xy, float(course_of(own_v)))
                b.altered = bool(role.gives_way)  # type: ignore[union-attr]
            elif b.altered and float(tc) <= 0.0:
                b.altered = False  # the own vessel is past: the course again
            v = self._velocity(b, base)
            end = p + v * (t1_s - t0_s)
            if self.raster.move_checks(*(np.array([c]) for c in (p[0], p[1], end[0], end[1])))[0][0]:
                v = np.zeros(2)  # the alteration would take it onto land: it stops instead
            b.history.append(np.array([t0_s, p[0], p[1], v[0], v[1]]))

    def _velocity(self, b: Behaving, base: FloatArray) -> FloatArray:
        if not b.altered:
            return base.copy()
        return velocity(float(course_of(base)) + self.turn_deg, float(np.hypot(*base)))

    def realized(self) -> Targets:
        """What every target did so far (a target that gives way: its states, a track), as :class:`Targets`."""
        rows = []
        for b in self.targets:
            if b.behaviour != GIVES_WAY:
                rows.append(b.rows)
                continue
            h = np.array(b.history)
            keep = np.concatenate([np.diff(h[:, 0]) > 0, [True]])  # a state replaced at the same time
            rows.append(h[keep])
        return Targets(tuple(b.ident for b in self.targets), tuple(rows))
