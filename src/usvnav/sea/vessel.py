"""Vessel models in SI units and the one integrator of a decision interval under a current (batched).

* ``paper``: the paper's kinematics (eqs. 5-8): the heading jumps to the command at the start of the step and
  the vessel sails straight through the water. It is the default: without a current a step is exactly
  :func:`usvnav.sea.kinematics.advance`. Its speed in m/s is nominal (the Otter's cruise), used only to turn
  a step into seconds and a current in m/s into px.
* ``otter``: Maritime Robotics' Otter USV as modelled in Fossen's Python Vehicle Simulator (``otter.py``:
  2.0 m long, top speed 6 knots = 3.09 m/s, yaw time constant ``T_yaw`` = 1 s, the autopilot's yaw rate at most
  10 deg/s). Heading response: first-order Nomoto yaw dynamics ``T r' + r = r_c`` under a heading autopilot
  whose yaw-rate command ``r_c = clip(w_h (psi_c - psi), +-r_max)`` has ``w_h = 1 / (4 T)`` (the critically
  damped linear loop). Sails at 3.0 m/s through the water.

A step lasts ``step_s = step_px * metres_per_px / speed_mps`` seconds (the scenario's step length through the
water), so a scenario's px per step is kept. Over it the ground velocity is the through-water velocity plus the
current; :func:`sail` integrates both in ``segments`` straight ground-track segments (each tested for collision
by the caller with the exact raster test): the heading dynamics with micro-steps of at most
:data:`MAX_DYNAMICS_STEP_S` while any vessel still turns (within :data:`SETTLED_RAD` of the command the autopilot
holds it exactly), the current's drift over each segment by the midpoint rule (exact in a uniform current).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from usvnav.sea.currents import CurrentField
from usvnav.sea.kinematics import wrap_angle

FloatArray = NDArray[np.float64]

MAX_DYNAMICS_STEP_S = 0.5
"""Longest micro-step (s) of the heading dynamics (Heun's method; the fastest pole is the rate-limited yaw's,
-1 / T = -1 / s for the Otter)."""


@dataclass(frozen=True)
class VesselModel:
    """How a vessel answers a heading command (module docstring)."""

    name: str
    speed_mps: float
    """Speed through the water (m/s)."""
    yaw_time_constant_s: float = 0.0
    """Nomoto time constant T (s); 0 with ``max_yaw_rate_dps`` None: the heading follows the command at once."""
    max_yaw_rate_dps: float | None = None
    """The autopilot's largest yaw rate (deg/s); None: unlimited (the paper's kinematics)."""

    @property
    def instantaneous(self) -> bool:
        return self.max_yaw_rate_dps is None

    def step_s(self, step_px: float, metres_per_px: float) -> float:
        """Seconds of one decision interval: the time to sail ``step_px`` px through the water."""
        return float(step_px) * float(metres_per_px) / self.speed_mps


VESSELS = {
    "paper": VesselModel("paper", 3.0),
    "otter": VesselModel("otter", 3.0, yaw_time_constant_s=1.0, max_yaw_rate_dps=10.0),
}
"""The named vessel models (``--vessel``)."""


class Track(NamedTuple):
    """What :func:`sail` returns: the ground track ``xs``, ``ys`` ((segments + 1, N) px, row 0 the start), the
    final heading and yaw rate (N,), and the mean current over the step (N,) m/s east / north."""

    xs: FloatArray
    ys: FloatArray
    phi: FloatArray
    r: FloatArray
    u_mean: FloatArray
    v_mean: FloatArray


def _drift(
    current: CurrentField | None, px: FloatArray, py: FloatArray, when: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The current's velocity (m/s east, north) at the points at the times (zero in still water)."""
    if current is None:
        return np.zeros_like(px), np.zeros_like(py)
    u, v = current.velocity(px, py, when)
    return np.asarray(u, np.float64), np.asarray(v, np.float64)


def _through_water(
    vessel: VesselModel, psi: FloatArray, rate: FloatArray, target: FloatArray, h: float, v_px: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The through-water displacement (px) over one segment of ``h`` s, with the heading and yaw rate at its end:
    heading micro-steps while any vessel still turns, then straight on the held heading."""
    if vessel.instantaneous or _settled(psi, rate, target).all():
        return v_px * h * np.cos(psi), v_px * h * np.sin(psi), psi, rate
    micro = max(1, math.ceil(h / MAX_DYNAMICS_STEP_S))
    dt = h / micro
    wx, wy = np.zeros_like(psi), np.zeros_like(psi)
    for i in range(micro):
        psi_new, rate = _heading_step(vessel, psi, rate, target, dt)
        mid = 0.5 * (psi + psi_new)
        wx += v_px * dt * np.cos(mid)
        wy += v_px * dt * np.sin(mid)
        psi = psi_new
        done = _settled(psi, rate, target)
        psi, rate = np.where(done, target, psi), np.where(done, 0.0, rate)  # the autopilot holds it
        if done.all():
            wx += v_px * (h - dt * (i + 1)) * np.cos(psi)
            wy += v_px * (h - dt * (i + 1)) * np.sin(psi)
            break
    return wx, wy, psi, rate


def sail(
    vessel: VesselModel,
    x: FloatArray,
    y: FloatArray,
    phi: FloatArray,
    r: FloatArray,
    phi_cmd: FloatArray,
    t: FloatArray,
    step_s: float,
    metres_per_px: float,
    current: CurrentField | None,
    segments: int,
) -> Track:
    """One decision interval of N vessels at ``(x, y)`` px with heading ``phi`` and yaw rate ``r`` (rad/s) at
    times ``t`` (s), commanded to heading ``phi_cmd``, in ``current`` (None: still water); see the module
    docstring."""
    n_seg = max(1, int(segments))
    h = step_s / n_seg
    v_px = vessel.speed_mps / metres_per_px  # px/s through the water
    xs = np.empty((n_seg + 1, x.size))
    ys = np.empty_like(xs)
    xs[0], ys[0] = x, y
    u_sum = np.zeros(x.size)
    v_sum = np.zeros(x.size)
    cx, cy = np.asarray(x, np.float64).copy(), np.asarray(y, np.float64).copy()
    psi = np.asarray(phi, np.float64).copy()
    rate = np.asarray(r, np.float64).copy()
    if vessel.instantaneous:
        psi = wrap_angle(np.asarray(phi_cmd, np.float64))
        rate = np.zeros_like(psi)
    target = np.asarray(phi_cmd, np.float64)
    tt = np.asarray(t, np.float64).copy()

    for k in range(n_seg):
        wx, wy, psi, rate = _through_water(vessel, psi, rate, target, h, v_px)
        # the current by the midpoint rule (RK2) over the segment: exact for a uniform current
        cu, cv = _drift(current, cx, cy, tt)
        cu, cv = _drift(
            current, cx + 0.5 * (wx + h * cu / metres_per_px), cy + 0.5 * (wy + h * cv / metres_per_px), tt + 0.5 * h
        )
        cx = cx + wx + h * cu / metres_per_px
        cy = cy + wy + h * cv / metres_per_px
        u_sum += cu * h
        v_sum += cv * h
        tt = tt + h
        xs[k + 1], ys[k + 1] = cx, cy
    return Track(xs, ys, wrap_angle(psi), rate, u_sum / step_s, v_sum / step_s)


SETTLED_RAD = 1e-4
"""Heading error (rad) and yaw rate (rad/s) below which the autopilot holds the commanded heading exactly."""


def _settled(psi: FloatArray, rate: FloatArray, target: FloatArray) -> NDArray[np.bool_]:
    out: NDArray[np.bool_] = (np.abs(target - psi) < SETTLED_RAD) & (np.abs(rate) < SETTLED_RAD)
    return out


def _yaw_rate_command(vessel: VesselModel, psi: FloatArray, target: FloatArray) -> FloatArray:
    t_yaw = max(vessel.yaw_time_constant_s, 1e-9)
    r_max = math.radians(vessel.max_yaw_rate_dps or 0.0)
    cmd: FloatArray = np.clip((target - psi) / (4.0 * t_yaw), -r_max, r_max)  # the command is within a turn
    return cmd


def _heading_step(
    vessel: VesselModel, psi: FloatArray, rate: FloatArray, target: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray]:
    """Heading and yaw rate after ``dt`` (Heun's method on ``psi' = r``, ``T r' = r_c - r``)."""
    t_yaw = max(vessel.yaw_time_constant_s, 1e-9)
    dr1 = (_yaw_rate_command(vessel, psi, target) - rate) / t_yaw
    psi_p, rate_p = psi + dt * rate, rate + dt * dr1
    dr2 = (_yaw_rate_command(vessel, psi_p, target) - rate_p) / t_yaw
    return psi + 0.5 * dt * (rate + rate_p), rate + 0.5 * dt * (dr1 + dr2)
