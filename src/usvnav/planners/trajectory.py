"""A trajectory a vehicle can follow: a planned route pulled straight where the margin allows, its corners rounded
into arcs the vessel can turn, sampled in time (position, heading, speed and time from departure every
``dt_s``), checked by the exact segment test against the safety margin, and sailed by the vessel model to confirm
it (:func:`sail_trajectory`: cross-track error and arrival time).

The turn radius of a vessel is its speed over its largest yaw rate (the Otter: 3 m/s at 10 deg/s, 17.2 m); the
arcs are :data:`RADIUS_FACTOR` times that where the legs and the margin allow, so that the heading autopilot
(which lags a turning command: :mod:`usvnav.sea.vessel`) keeps up, and no tighter than the vessel can turn unless a
leg is too short for the arc's tangent (then :attr:`Trajectory.turnable` says so). An
arc cuts inside its corner by ``R (1 / cos(theta / 2) - 1)``; the legs are pulled straight against the margin grown
by that much, so the rounded corners keep the margin too (checked, and reported where one cannot). The paper's
vessel turns on the spot (its heading jumps to the command): its trajectory keeps the corners. Calm water: the
speed over ground is the speed through the water."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.maps.grid import OccupancyGrid
from usvnav.sea.vessel import VesselModel

FloatArray = NDArray[np.float64]

RADIUS_FACTOR = 2.0
"""Arcs of this many times the vessel's tightest turn, where room allows."""
DT_S = 1.0
"""The trajectory's sampling interval (s) by default."""
LOOKAHEAD_RADII = 1.5
"""The pure-pursuit autopilot of :func:`sail_trajectory` aims this many turn radii ahead (at least 10 m): on
Portsmouth's and Plymouth's own missions 25 m kept the Otter within 1.5 m of the trajectory, 52 m let it cut
corners by up to 8 m, 10 m made it weave by up to 3 m (docs/results/routes.md)."""
ROOM_FOR_DEG = 60.0
"""The legs are pulled straight leaving room for the arc of a corner this sharp (the paper vessel's largest turn
per step) to keep the margin."""


@dataclass(frozen=True)
class Trajectory:
    """Samples every ``dt_s`` from departure to arrival: ``t_s`` (N,), ``xy`` (N, 2) px, ``heading`` (N,) rad (the
    map frame), ``speed_mps``; ``line`` the dense smoothed path (M, 2) px it samples; ``radius_m`` the least arc
    radius used (inf: no corner rounded); ``keeps_margin`` whether the exact segment test finds the smoothed path
    clear of the margin (but for the legs a start or goal inside it needs); ``min_clearance_px`` its exact least
    distance from land."""

    t_s: FloatArray
    xy: FloatArray
    heading: FloatArray
    speed_mps: float
    line: FloatArray
    radius_m: float
    keeps_margin: bool
    min_clearance_px: float
    turnable: bool
    """Whether every arc is at least the vessel's tightest turn (False where a leg is too short for its arc)."""

    @property
    def eta_s(self) -> float:
        return float(self.t_s[-1])


def turn_radius_m(vessel: VesselModel, speed_mps: float) -> float:
    """The tightest turn (m) of ``vessel`` at ``speed_mps``: 0 for a vessel whose heading jumps."""
    if vessel.max_yaw_rate_dps is None:
        return 0.0
    return speed_mps / math.radians(vessel.max_yaw_rate_dps)


def _pull_straight(points: FloatArray, clear: Any) -> FloatArray:
    """From each kept point the farthest later one whose straight leg ``clear(a, b)`` accepts (the next point
    always): the route with its legs pulled taut."""
    out, i, last = [points[0]], 0, len(points) - 1
    while i < last:
        later = np.arange(i + 1, last + 1)
        ok = clear(np.repeat(points[i : i + 1], later.size, axis=0), points[later])
        ok[0] = True
        i = int(later[np.flatnonzero(ok)[-1]])
        out.append(points[i])
    return np.array(out)


def _fillet(a: FloatArray, v: FloatArray, b: FloatArray, radius: float, step: float) -> tuple[FloatArray, float]:
    """The corner ``a``-``v``-``b`` rounded by an arc of ``radius`` (px; shrunk so its tangent points stay within
    half of each leg), as points every ``step`` px; and the radius used (0: no corner)."""
    u1, u2 = v - a, b - v
    l1, l2 = float(np.hypot(*u1)), float(np.hypot(*u2))
    if l1 == 0 or l2 == 0:
        return v[None], 0.0
    u1, u2 = u1 / l1, u2 / l2
    theta = math.acos(float(np.clip(u1 @ u2, -1.0, 1.0)))
    if theta < 1e-6:
        return v[None], 0.0
    d = min(radius * math.tan(theta / 2), 0.5 * l1, 0.5 * l2)
    r = d / math.tan(theta / 2)
    p1 = v - u1 * d
    side = 1.0 if u1[0] * u2[1] - u1[1] * u2[0] > 0 else -1.0  # left turn: the centre is on the left
    centre = p1 + side * r * np.array([-u1[1], u1[0]])
    a0 = math.atan2(p1[1] - centre[1], p1[0] - centre[0])
    n = max(int(math.ceil(r * theta / step)), 2)
    angles = a0 + side * np.linspace(0.0, theta, n + 1)
    return centre + r * np.column_stack([np.cos(angles), np.sin(angles)]), r


def smooth(points: FloatArray, radius_px: float, keeps: Any, step: float = 0.25) -> tuple[FloatArray, float]:
    """The polyline ``points`` with every corner rounded at ``radius_px`` (halved down to the vessel's tightest
    turn, ``radius_px / RADIUS_FACTOR``, where the arc would leave the water ``keeps(a, b)`` accepts; tighter only
    where a leg is too short for the arc's tangent): ``(line, least radius used)``."""
    line = [points[0][None]]
    least = math.inf
    tightest = radius_px / RADIUS_FACTOR
    for i in range(1, len(points) - 1):
        a, v, b = points[i - 1], points[i], points[i + 1]
        r = radius_px
        while True:
            arc, used = _fillet(a, v, b, r, step)
            good = bool(keeps(arc[:-1], arc[1:]).all()) if len(arc) > 1 else True
            if good or r <= tightest * 1.0001:
                break
            r = max(r / 2, tightest)
        if used > 0:
            least = min(least, used)
        line.append(arc)
    line.append(points[-1][None])
    return np.concatenate(line), least


def _depart(points: FloatArray, heading: float | None, radius_px: float, keeps: Any) -> FloatArray:
    """The route with a point ahead of the start along its ``heading``, so that the trajectory leaves the start on
    its heading and turns onto the first leg by an arc (where that point is clear and the turn is not nil)."""
    if heading is None or len(points) < 2:
        return points
    u = np.array([math.cos(heading), math.sin(heading)])
    leg = points[1] - points[0]
    length = float(np.hypot(*leg))
    theta = math.acos(float(np.clip(u @ leg / max(length, 1e-12), -1.0, 1.0)))
    if theta < 1e-3 or theta > math.radians(170.0):
        return points
    ahead = points[0] + u * min(2.0 * radius_px * math.tan(theta / 2), 0.5 * length)
    if not keeps(points[:1], ahead[None])[0] or not keeps(ahead[None], points[1:2])[0]:
        return points
    return np.vstack([points[:1], ahead, points[1:]])


def trajectory(
    grid: OccupancyGrid, points: FloatArray, vessel: VesselModel, speed_mps: float, margin: Any = None,
    dt_s: float = DT_S, start_heading: float | None = None, exempt_px: tuple[float, float] = (0.0, 0.0),
) -> Trajectory:  # fmt: skip
    """The trajectory of the route ``points`` (K, 2) px for ``vessel`` at ``speed_mps`` (see the module docstring);
    ``margin`` the :class:`usvnav.maps.margin.MarginMap` it keeps (None: the land itself); ``start_heading`` (rad,
    the map frame): the vessel's heading at the start, which the trajectory leaves on; ``exempt_px``: the lengths
    of the route's first and last legs that lie within the margin by design (a start or goal inside it), left out
    of the margin check with the arcs that join them."""
    from usvnav.maps.geometry import CollisionRaster
    from usvnav.maps.margin import MarginMap, route_clearance

    mpp = grid.metres_per_px
    raster = margin.raster if margin is not None else CollisionRaster.build(grid, 0)

    def keeps(a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
        return ~raster.segment_blocked(a[:, 0], a[:, 1], b[:, 0], b[:, 1])

    pts = np.asarray(points, np.float64)[:, :2]
    radius_px = RADIUS_FACTOR * turn_radius_m(vessel, speed_mps) / mpp
    if radius_px > 0 and len(pts) > 2:
        cut = radius_px * (1.0 / math.cos(math.radians(ROOM_FOR_DEG) / 2) - 1.0)  # an arc's cut into its corner
        base = margin.clearance_px if margin is not None else 0.0
        wide = MarginMap.build(grid, base + cut).raster

        def wide_keeps(a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
            return ~wide.segment_blocked(a[:, 0], a[:, 1], b[:, 0], b[:, 1])

        pulled = _depart(_pull_straight(pts, wide_keeps), start_heading, radius_px, keeps)
        line, least = smooth(pulled, radius_px, keeps)
    else:
        line, least = pts, math.inf
    if len(line) < 2:
        raise ValueError("a trajectory needs a route of at least two points")
    seg = np.hypot(*np.diff(line, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    mid = 0.5 * (s[:-1] + s[1:])
    join = 2.0 * radius_px  # an arc's tangent points lie at most 1.73 radii from its corner (a 120 deg turn)
    checked = (mid > (exempt_px[0] + join if exempt_px[0] else -1.0)) & (
        mid < (s[-1] - exempt_px[1] - join if exempt_px[1] else np.inf)
    )
    ok = bool(keeps(line[:-1][checked], line[1:][checked]).all())
    v_px = speed_mps / mpp
    t_end = s[-1] / v_px
    t = np.append(np.arange(0.0, t_end, dt_s), t_end)
    xy = np.column_stack([np.interp(t * v_px, s, line[:, 0]), np.interp(t * v_px, s, line[:, 1])])
    d = np.diff(line, axis=0)
    seg_heading = np.arctan2(d[:, 1], d[:, 0])
    k = np.clip(np.searchsorted(s, t * v_px, side="right") - 1, 0, len(seg_heading) - 1)
    return Trajectory(t, xy, seg_heading[k], float(speed_mps), line, least * mpp, ok, route_clearance(grid, line),
                      least * mpp >= turn_radius_m(vessel, speed_mps) * (1 - 1e-9))  # fmt: skip


def sail_trajectory(
    grid: OccupancyGrid, traj: Trajectory, vessel: VesselModel, lookahead_m: float | None = None
) -> dict[str, Any]:
    """Sail ``traj`` with ``vessel``'s model (:func:`usvnav.sea.vessel.sail`, 1 s steps, calm water) under a
    pure-pursuit autopilot aiming ``lookahead_m`` (default :data:`LOOKAHEAD_RADII` turn radii, at least 10 m)
    ahead along the trajectory from the point nearest the vessel: the largest cross-track error (m, the distance
    to the smoothed path), the arrival time (s; the vessel abreast of the trajectory's end) against the ETA, and the
    least exact clearance of the track sailed (px)."""
    from dataclasses import replace

    from usvnav.maps.margin import route_clearance
    from usvnav.sea.vessel import sail

    mpp = grid.metres_per_px
    vessel = replace(vessel, speed_mps=traj.speed_mps)  # the trajectory's speed through the (calm) water
    line = traj.line
    seg = np.hypot(*np.diff(line, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    look = (lookahead_m or max(LOOKAHEAD_RADII * turn_radius_m(vessel, traj.speed_mps), 10.0)) / mpp
    x, y, phi, r = (np.array([v], np.float64) for v in (*line[0], float(traj.heading[0]), 0.0))
    track, xte, t, seg_i = [line[0].copy()], 0.0, 0.0, 0
    step_px = traj.speed_mps / mpp
    for _ in range(int(3 * traj.eta_s) + 100):
        seg_i, along, off = _project(line, s, seg_i, x[0], y[0], look)
        xte = max(xte, off)
        if along >= s[-1] - step_px:
            break
        target = along + look
        tx, ty = np.interp(target, s, line[:, 0]), np.interp(target, s, line[:, 1])
        cmd = phi + np.remainder(math.atan2(ty - y[0], tx - x[0]) - phi + math.pi, 2 * math.pi) - math.pi
        tr = sail(vessel, x, y, phi, r, cmd, np.array([t]), 1.0, mpp, None, 1)
        x, y, phi, r = tr.xs[-1], tr.ys[-1], tr.phi, tr.r
        t += 1.0
        track.append(np.array([x[0], y[0]]))
    t += (s[-1] - along) / step_px  # the last part of a step
    path = np.array(track)
    return {"cross_track_max_m": xte * mpp, "arrival_s": t, "eta_s": traj.eta_s,
            "arrival_over_eta": t / traj.eta_s if traj.eta_s > 0 else math.nan,
            "min_clearance_px": route_clearance(grid, path), "track": path}  # fmt: skip


def _project(line: FloatArray, s: FloatArray, first: int, x: float, y: float, reach: float
             ) -> tuple[int, float, float]:  # fmt: skip
    """The point of ``line`` nearest to ``(x, y)`` among its segments from ``first`` on, up to ``4 reach`` px of
    arc further (never back along it): ``(segment, arc length there, distance)``."""
    last = int(np.searchsorted(s, s[first] + 4 * reach + 1.0)) + 1
    a, b = line[first : min(last, len(line) - 1)], line[first + 1 : min(last, len(line) - 1) + 1]
    u = b - a
    n2 = np.einsum("ij,ij->i", u, u)
    tt = np.clip(np.divide((x - a[:, 0]) * u[:, 0] + (y - a[:, 1]) * u[:, 1], n2, out=np.zeros_like(n2),
                           where=n2 > 0), 0.0, 1.0)  # fmt: skip
    d = np.hypot(a[:, 0] + tt * u[:, 0] - x, a[:, 1] + tt * u[:, 1] - y)
    k = int(np.argmin(d))
    return first + k, float(s[first + k] + tt[k] * np.sqrt(n2[k])), float(d[k])


def trajectory_report(grid: OccupancyGrid, traj: Trajectory, vessel: VesselModel) -> dict[str, Any]:
    """The plan JSON's ``trajectory``: the smoothed path's check and the vessel model's sail of it, in metres."""
    sailed = sail_trajectory(grid, traj, vessel)
    mpp = grid.metres_per_px
    return {
        "vessel": vessel.name, "speed_mps": traj.speed_mps, "dt_s": float(np.diff(traj.t_s[:2])[0]) if len(traj.t_s) > 1
        else DT_S, "samples": len(traj.t_s), "eta_s": traj.eta_s,
        "least_radius_m": traj.radius_m if math.isfinite(traj.radius_m) else None,
        "tightest_turn_m": turn_radius_m(vessel, traj.speed_mps), "turnable": traj.turnable,
        "keeps_margin": traj.keeps_margin,
        "min_clearance_m": traj.min_clearance_px * mpp,
        "sailed": {"cross_track_max_m": sailed["cross_track_max_m"], "arrival_s": sailed["arrival_s"],
                   "arrival_over_eta": sailed["arrival_over_eta"],
                   "min_clearance_m": sailed["min_clearance_px"] * mpp},
    }  # fmt: skip
