"""The rl planner among moving targets: the generalist's policy rollout with the targets simulated alongside the own
vessel, constrained by the collision regulations.

Every decision tries, on branches of the core (:meth:`usvnav.envs.generalist.GeneralistCore.branch`), each of
the 13 heading changes held for each of ``holds`` steps (straight on after the turn) and then the greedy policy,
``horizon`` steps in all, as the plain lookahead does (:func:`usvnav.training.rollout.greedy_paths`); every such
branch once from now and once after standing on (straight on until every stand-on duty below has ended). The
targets move as the lookahead is told they will: a file's as its rows say (constant velocity, or the track
given), and targets that answer the own vessel (:class:`TargetWorld`) as their state at the decision, held. Each
branch is then judged:

* **safe**: no land, and every target's closest approach over the branch (exact on each step, both moving
  straight) at least ``margin`` times the ship domain; **near-safe**: neither within the next ``near_steps``;
* **compliant** with the rule of every target the own vessel met a risk with, classified at first risk as
  :func:`usvnav.traffic.judge.judge` does (so the plan is judged by the rules it was planned by):
  head-on (rule 14): no turn to port beyond ``rules.steady_deg`` of the course at first risk until the closest
  approach, and an alteration to starboard of ``rules.apparent_deg`` (rule 8) by then; crossing give-way (rules
  15, 16): an apparent alteration, and passing astern of the target; stand-on and being overtaken (rule 17): the
  course kept within ``rules.steady_deg`` until the time to the closest approach is down to
  ``rules.stand_on_share`` of what it was at first risk; overtaking (rule 13): safe suffices. Inside the branches
  the policy's own moves are held from turning a head-on vessel to port (:meth:`_Branches.no_port_turn`).

The move taken is the first of the best branch: safe and compliant, else compliant and near-safe (the rules first
while a danger is still beyond ``near_steps``: a stand-on vessel holds on), else safe, else near-safe, else the one
whose least approach is largest; within a class the generalist's own order (arriving soonest, else least geodesic
distance to go), ties kept on the greedy move.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.core import BatchedCore
from usvnav.envs.single.config import SINGLE_ACTIONS_RAD
from usvnav.traffic.encounters import Encounter, classify, closest_approach, relative_bearing_deg
from usvnav.traffic.judge import Rules, at_risk
from usvnav.traffic.targets import Targets, course_of, heading_to_course
from usvnav.training.rollout import EpisodeTally, MissionRollouts, apply_actions, one_blas_thread

FloatArray = NDArray[np.float64]
STRAIGHT = 6
"""The action that keeps the heading."""
_ROLES = (None, *Encounter)
"""Role codes: 0 no risk met, then the encounters in their enum's order."""
_HEAD_ON, _GIVE_WAY = _ROLES.index(Encounter.HEAD_ON), _ROLES.index(Encounter.CROSSING_GIVE_WAY)
_STAND_ON = (_ROLES.index(Encounter.CROSSING_STAND_ON), _ROLES.index(Encounter.OVERTAKEN))


@dataclass(frozen=True)
class TrafficAvoidance:
    """The traffic lookahead's settings (times in steps of the own vessel)."""

    holds: tuple[int, ...] = (1, 3, 6)
    """Steps a branch's first heading change is held (straight on after it) before the policy takes over."""
    margin: float = 1.5
    """A branch is safe when every predicted approach is at least this many ship domains: room for the heading
    changes of 10 deg and the steps between decisions."""
    near_steps: int = 6
    """A danger beyond this many steps still leaves time to act: the rules come first until then."""


@dataclass
class _Roles:
    """Per env and target (N, K): the encounter met at first risk (a :data:`_ROLES` code), the course then (true
    deg), when the stand-on vessel may act (s), and the largest alterations to starboard and to port since."""

    code: NDArray[np.int64]
    course: FloatArray
    release_t: FloatArray
    starboard: FloatArray
    port: FloatArray

    @classmethod
    def empty(cls, n: int, k: int) -> _Roles:
        z = np.zeros((n, k))
        return cls(np.zeros((n, k), np.int64), z.copy(), z.copy(), z.copy(), z.copy())


def _own_velocity(core: BatchedCore, idx: NDArray[np.intp], dt: FloatArray) -> FloatArray:
    s = core.speed[idx] / dt
    return np.stack([s * np.cos(core.phi[idx]), s * np.sin(core.phi[idx])], axis=-1)


def _now(targets: Targets, t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(K, N, 2) every target's position and velocity at each env's own time ``t`` (N,)."""
    return targets.positions(t), targets.velocities(t)


def _meet_risks(
    core: BatchedCore, idx: NDArray[np.intp], t: FloatArray, dt: FloatArray, targets: Targets, rules: Rules,
    roles: _Roles,
) -> None:  # fmt: skip
    """Classify every target that has just become a risk of collision, as the judge does
    (:func:`usvnav.traffic.judge.at_risk`, the own course and speed held)."""
    p, v = np.stack([core.x[idx], core.y[idx]], axis=-1), _own_velocity(core, idx, dt)
    course = heading_to_course(core.phi[idx])
    tp, tv = _now(targets, t)
    for j in range(len(targets.ids)):
        d, tc = closest_approach(p, v, tp[j], tv[j])
        for e in np.flatnonzero((roles.code[idx, j] == 0) & at_risk(d, tc, rules)):
            enc = classify(p[e], float(course[e]), tp[j, e], float(course_of(tv[j, e])))
            row = idx[e]
            roles.code[row, j] = _ROLES.index(enc)
            roles.course[row, j] = course[e]
            roles.release_t[row, j] = t[e] + (1.0 - rules.stand_on_share) * tc[e]


def _record_turns(
    core: BatchedCore, idx: NDArray[np.intp], before: FloatArray, t: FloatArray, dt: FloatArray, targets: Targets,
    roles: _Roles,
) -> None:  # fmt: skip
    """After a move from positions ``before`` (n, 2) at times ``t``: the largest alterations from each met target's
    course at first risk, counted while the target was still closing (the judge counts them until the CPA)."""
    tp, tv = _now(targets, t)
    v = np.stack([core.x[idx], core.y[idx]], axis=-1) - before
    turn = np.mod(heading_to_course(core.phi[idx])[:, None] - roles.course[idx] + 180.0, 360.0) - 180.0
    for j in range(len(targets.ids)):
        closing = closest_approach(before, v / dt[:, None], tp[j], tv[j])[1] > 0
        met = (roles.code[idx, j] > 0) & closing
        roles.starboard[idx, j] = np.where(
            met, np.maximum(roles.starboard[idx, j], turn[:, j]), roles.starboard[idx, j]
        )
        roles.port[idx, j] = np.where(met, np.maximum(roles.port[idx, j], -turn[:, j]), roles.port[idx, j])


class TargetWorld(Protocol):
    """Targets that may answer the own vessel: what the lookahead is told of them at a time (``forecast``), how
    they move on over one own step (``step``), and what they did (``realized``)."""

    def forecast(self, t_s: float) -> Targets: ...

    def step(self, t0_s: float, t1_s: float, own_xy: FloatArray, own_v: FloatArray) -> None: ...

    def realized(self) -> Targets: ...


class GivenTargets:
    """Targets as given (a file's): they move as their rows say whatever the own vessel does, and the lookahead
    is told their rows."""

    def __init__(self, targets: Targets) -> None:
        self.targets = targets

    def forecast(self, t_s: float) -> Targets:
        return self.targets

    def step(self, t0_s: float, t1_s: float, own_xy: FloatArray, own_v: FloatArray) -> None:
        return None

    def realized(self) -> Targets:
        return self.targets


@one_blas_thread
def traffic_paths(
    core: BatchedCore, agent: Any, targets: Targets | TargetWorld, dt_s: FloatArray, rules: Rules, horizon: int,
    config: TrafficAvoidance | None = None, t0_s: float = 0.0,
) -> MissionRollouts:  # fmt: skip
    """Greedy episodes of all N envs at once among ``targets`` (px and px/s: given, or a :class:`TargetWorld` that
    answers the own vessel, then of one env), every decision the traffic lookahead's (module docstring) over
    ``horizon`` steps; ``dt_s`` (N,) the seconds each env's step takes, from ``t0_s`` on (the targets' time of
    the first step). ``rules`` in px and s."""
    import time

    cfg = config or TrafficAvoidance()
    world = GivenTargets(targets) if isinstance(targets, Targets) else targets
    if not isinstance(targets, Targets) and core.num_envs != 1:
        raise ValueError("targets that answer the own vessel share the water with one env at a time")
    dt = np.broadcast_to(np.asarray(dt_s, np.float64), (core.num_envs,)).copy()
    tally, roles = EpisodeTally(core), _Roles.empty(core.num_envs, len(world.forecast(t0_s).ids))
    decide, obs = 0.0, core.observe()
    for step in range(core.config.max_steps):
        t0 = time.perf_counter()
        a = np.array(agent.greedy(obs, core.mask if core.shielded else None))
        idx = np.flatnonzero(tally.running)
        t = t0_s + step * dt[idx]
        seen = world.forecast(float(t[0]) if t.size else t0_s)
        _meet_risks(core, idx, t, dt[idx], seen, rules, roles)
        a[idx] = _traffic_moves(core, agent, idx, a[idx], t, dt[idx], seen, rules, roles, horizon, cfg)
        decide += time.perf_counter() - t0
        before = np.stack([core.x[idx], core.y[idx]], axis=-1)
        out = apply_actions(core, agent, a)
        _record_turns(core, idx, before, t, dt[idx], seen, roles)
        if t.size:
            moved = np.stack([core.x[idx], core.y[idx]], axis=-1)
            world.step(float(t[0]), float(t[0] + dt[idx][0]), before[0], (moved[0] - before[0]) / dt[idx][0])
        obs = out.obs
        if not tally.add(core, out):
            break
    return tally.result(decide)


class _Branches:
    """The branches of one decision: per env, every heading change held for every ``holds`` steps, once at once
    and once after standing on (straight on for ``delay`` steps: until every stand-on duty ends), then the
    policy; each row's first move (``move``) and what it sailed."""

    def __init__(
        self, core: BatchedCore, idx: NDArray[np.intp], holds: tuple[int, ...], delay: NDArray[np.int64]
    ) -> None:
        k, h = core.n_actions, len(holds)
        self.per_env = 2 * k * h
        self.rows = np.repeat(idx, self.per_env)
        self.turn = np.tile(np.repeat(np.arange(k), h), 2 * idx.size)
        self.hold = np.tile(np.asarray(holds), 2 * k * idx.size)
        self.delay = np.where(np.tile(np.repeat([False, True], k * h), idx.size), np.repeat(delay, self.per_env), 0)
        self.move = np.where(self.delay > 0, STRAIGHT, self.turn)
        self.sim: Any = core.branch(self.rows)
        everywhere = np.ones(self.rows.size, bool)
        self.allowed = self.sim.mask[np.arange(self.rows.size), self.move] if core.shielded else everywhere

    head_on_until: FloatArray | None = None
    """Per row the step (a float) until which a vessel meeting a target head-on turns nowhere to port of
    ``head_on_course`` (true deg) beyond the steady band: the policy's moves are held to it (rule 14)."""
    head_on_course: FloatArray | None = None
    steady_deg: float = 5.0

    def no_port_turn(self, act: NDArray[np.integer], phi: FloatArray, h: int) -> NDArray[np.integer]:
        """``act`` with every move that would turn a head-on vessel to port replaced by the allowed move nearest
        to it."""
        if self.head_on_until is None or self.head_on_course is None:
            return act
        active = h < self.head_on_until
        if not active.any():
            return act
        course = heading_to_course(phi[:, None] + SINGLE_ACTIONS_RAD[None, :])  # (R, 13) after each move
        turn = np.mod(course - self.head_on_course[:, None] + 180.0, 360.0) - 180.0
        ok = turn >= -self.steady_deg
        rows = np.arange(act.size)
        bad = active & ~ok[rows, act] & ok.any(axis=1)
        if not bad.any():
            return act
        gap = np.where(ok, np.abs(np.arange(ok.shape[1])[None, :] - act[:, None]), 10**6)
        return np.where(bad, np.argmin(gap, axis=1), act)

    def _planned(self, h: int, greedy: NDArray[np.integer]) -> NDArray[np.integer]:
        """Every row's action on step ``h``."""
        held = (h < self.delay) | ((h > self.delay) & (h < self.delay + self.hold))
        return np.where(held, STRAIGHT, np.where(h == self.delay, self.turn, greedy))

    def sail(self, agent: Any, horizon: int) -> None:
        """Sail every branch ``horizon`` steps: ``xy`` (R, H + 1, 2), ``phi`` (R, H + 1), ``sailed`` (R, H)
        whether the row was still under way on that step, ``outcome`` +1 arrived / -1 hit land / 0, ``ended``."""
        sim, r = self.sim, self.rows.size
        self.xy, self.phi = np.empty((r, horizon + 1, 2)), np.empty((r, horizon + 1))
        self.sailed = np.zeros((r, horizon), bool)
        self.xy[:, 0, 0], self.xy[:, 0, 1], self.phi[:, 0] = sim.x, sim.y, sim.phi
        alive, self.outcome, self.ended = np.ones(r, bool), np.zeros(r), np.full(r, float(horizon))
        out = sim.step(self.move)
        for h in range(horizon):
            self.sailed[:, h] = alive
            self.xy[:, h + 1, 0] = np.where(alive, sim.x, self.xy[:, h, 0])
            self.xy[:, h + 1, 1] = np.where(alive, sim.y, self.xy[:, h, 1])
            self.phi[:, h + 1] = np.where(alive, sim.phi, self.phi[:, h])
            arrived, crashed = alive & out.success, alive & out.collision
            self.outcome[arrived], self.outcome[crashed], self.ended[arrived | crashed] = 1.0, -1.0, h
            alive &= ~(out.terminated | out.truncated)
            if h + 1 == horizon:
                break
            if not alive.any():
                self.xy[:, h + 2 :], self.phi[:, h + 2 :] = self.xy[:, h + 1 : h + 2], self.phi[:, h + 1 : h + 2]
                break
            act = self._planned(h + 1, np.asarray(agent.greedy(out.obs, sim.mask if sim.shielded else None)))
            out = sim.step(self.no_port_turn(act, sim.phi, h + 1))
        self.to_go = sim.to_go / sim.speed


def _at(a: FloatArray, k: NDArray[np.intp]) -> FloatArray:
    """``a[j, r, k[j, r]]`` for an array (K, R, H, ...) and steps ``k`` (K, R)."""
    kk = k.reshape(k.shape + (1,) * (a.ndim - 2))
    return np.take_along_axis(a, kk, axis=2)[:, :, 0]


def _approaches(
    b: _Branches, t: FloatArray, dt: FloatArray, targets: Targets, radius: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per target and branch (K, R): the least distance over the branch and its time, the own and the target's
    positions then (K, R, 2) and the target's course (K, R); and per branch (R,) the first step on which some
    target comes within ``radius`` (inf: none)."""
    r, h1 = b.xy.shape[:2]
    n = len(targets.ids)
    times = t[:, None] + dt[:, None] * np.arange(h1)[None, :]  # (R, H + 1)
    q = targets.positions(times.ravel()).reshape(n, r, h1, 2)
    qv = targets.velocities(times.ravel()).reshape(n, r, h1, 2)
    own = np.broadcast_to(b.xy[None], q.shape)
    r0, r1 = q[:, :, :-1] - own[:, :, :-1], q[:, :, 1:] - own[:, :, 1:]
    w = r1 - r0
    ww = np.einsum("krhi,krhi->krh", w, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.clip(np.where(ww > 0, -np.einsum("krhi,krhi->krh", r0, w) / ww, 0.0), 0.0, 1.0)
    d = np.linalg.norm(r0 + w * s[..., None], axis=-1)
    d = np.where(b.sailed[None] & np.isfinite(d), d, np.inf)  # (K, R, H)
    k = np.argmin(d, axis=-1)
    least, sk = _at(d, k), _at(s, k)
    when = _at(np.broadcast_to(times[None, :, :-1], d.shape), k) + sk * dt[None, :]
    own_at = _at(own[:, :, :-1], k) + sk[..., None] * (_at(own[:, :, 1:], k) - _at(own[:, :, :-1], k))
    target_at = _at(q[:, :, :-1], k) + sk[..., None] * (_at(q[:, :, 1:], k) - _at(q[:, :, :-1], k))
    inside = (d < radius).any(axis=0)  # (R, H)
    first = np.where(inside.any(axis=1), np.argmax(inside, axis=1), np.inf)
    return least, when, own_at, target_at, course_of(_at(qv[:, :, :-1], k)), first


def _compliant(
    b: _Branches, t: FloatArray, dt: FloatArray, roles: _Roles, when: FloatArray, own: FloatArray,
    tq: FloatArray, tcourse: FloatArray, rules: Rules,
) -> NDArray[np.bool_]:  # fmt: skip
    """(R,) whether each branch keeps the rule of every target met (module docstring)."""
    e = b.rows
    code, c0 = roles.code[e].T, roles.course[e].T  # (K, R)
    course = heading_to_course(b.phi[:, 1:])  # (R, H) the course of each step
    turn = np.mod(course[None] - c0[..., None] + 180.0, 360.0) - 180.0  # (K, R, H), + to starboard
    start = t[:, None] + dt[:, None] * np.arange(course.shape[1])[None, :]  # (R, H) each step's start
    before = b.sailed[None] & (start[None] < when[..., None])  # the steps begun before the CPA
    star = np.maximum(roles.starboard[e].T, np.where(before, turn, 0.0).max(axis=-1))
    port = np.maximum(roles.port[e].T, np.where(before, -turn, 0.0).max(axis=-1))
    ok = np.ones(code.shape, bool)
    head_on = code == _HEAD_ON
    ok &= ~head_on | ((port <= rules.steady_deg) & (star >= rules.apparent_deg))
    astern = (relative_bearing_deg(tq, tcourse, own) >= 90.0) & (relative_bearing_deg(tq, tcourse, own) <= 270.0)
    ok &= ~(code == _GIVE_WAY) | ((np.maximum(star, port) >= rules.apparent_deg) & astern)
    holding = b.sailed[None] & (start[None] < roles.release_t[e].T[..., None])
    kept = np.where(holding, np.abs(turn), 0.0).max(axis=-1) <= rules.steady_deg
    ok &= ~np.isin(code, _STAND_ON) | kept
    return ok.all(axis=0)


_BEST = 1e9


def _hold_head_on(
    b: _Branches, core: BatchedCore, idx: NDArray[np.intp], t: FloatArray, dt: FloatArray, targets: Targets,
    rules: Rules, roles: _Roles,
) -> None:  # fmt: skip
    """Tell the branches how long each env still meets a target head-on, and its course at first risk: until the
    two would have met closing at their speeds' sum, half as long again (the own vessel, turned away, closes
    slower) and two steps more."""
    head = roles.code[idx] == _HEAD_ON  # (n, K)
    if not head.any():
        return
    tp, tv = _now(targets, t)  # (K, n, 2)
    p = np.stack([core.x[idx], core.y[idx]], axis=-1)
    gap = np.linalg.norm(tp - p[None], axis=-1).T  # (n, K)
    closing = np.linalg.norm(tv, axis=-1).T + core.speed[idx][:, None] / dt[:, None]
    steps = np.where(head & np.isfinite(gap), 1.5 * gap / closing / dt[:, None] + 2.0, 0.0)
    k = np.argmax(steps, axis=1)
    n = np.arange(idx.size)
    b.head_on_until = np.repeat(steps[n, k], b.per_env)
    b.head_on_course = np.repeat(roles.course[idx][n, k], b.per_env)
    b.steady_deg = rules.steady_deg


def _traffic_moves(
    core: BatchedCore, agent: Any, idx: NDArray[np.intp], greedy: NDArray[np.integer], t: FloatArray,
    dt: FloatArray, targets: Targets, rules: Rules, roles: _Roles, horizon: int, cfg: TrafficAvoidance,
) -> NDArray[np.int64]:  # fmt: skip
    """The traffic lookahead's move for each env ``idx`` at times ``t`` (module docstring)."""
    if idx.size == 0:
        return np.zeros(0, np.int64)
    standing = np.isin(roles.code[idx], _STAND_ON) & (roles.release_t[idx] > t[:, None])
    until = np.where(standing, roles.release_t[idx], t[:, None]).max(axis=1, initial=0.0)
    delay = np.clip(np.ceil((until - t) / dt), 0, horizon - 1).astype(np.int64)
    b = _Branches(core, idx, cfg.holds, delay)
    _hold_head_on(b, core, idx, t, dt, targets, rules, roles)
    b.sail(agent, horizon)
    env = np.repeat(np.arange(idx.size), b.per_env)
    tr, dtr = t[env], dt[env]
    least, when, own, tq, tcourse, intrusion = _approaches(b, tr, dtr, targets, cfg.margin * rules.domain_radius)
    ok = _compliant(b, tr, dtr, roles, when, own, tq, tcourse, rules)
    bad = np.minimum(intrusion, np.where(b.outcome < 0, b.ended, np.inf))
    safe, near = bad == np.inf, bad >= cfg.near_steps
    tier = np.select([~b.allowed, ok & safe, ok & near, safe, near], [0, 5, 4, 3, 2], default=1)
    closest = least.min(axis=0, initial=np.inf)
    second = np.where((tier == 5) | (tier == 3), 0.0, np.minimum(closest, 1e6))
    score = np.where(b.outcome > 0, _BEST - b.ended, np.where(b.outcome < 0, b.ended - _BEST, -b.to_go))
    keep = b.move == greedy[env]
    rank = np.empty(b.rows.size, np.int64)
    rank[np.lexsort((keep, score, second, tier))] = np.arange(b.rows.size)
    best = rank.reshape(idx.size, b.per_env).argmax(axis=1)
    return b.move.reshape(idx.size, b.per_env)[np.arange(idx.size), best].astype(np.int64)
