"""Constant-surge-speed kinematics (paper eqs. 5-8 and 12), batched over any array shape."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def wrap_angle(a: FloatArray) -> FloatArray:
    """Wrap radians into (-pi, pi]."""
    w = np.remainder(np.asarray(a, np.float64) + math.pi, 2.0 * math.pi) - math.pi
    # remainder maps the (-pi) end to -pi; the world frame keeps (-pi, pi] (docs/guide/maps.md).
    result: FloatArray = np.where(w <= -math.pi, w + 2.0 * math.pi, w)
    return result


def advance(
    x: FloatArray, y: FloatArray, phi: FloatArray, dphi: float | FloatArray, speed: float | FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One step: turn by ``dphi`` rad, then move ``speed`` px along the new heading.

    ``phi' = wrap(phi + dphi); x' = x + v cos(phi'); y' = y + v sin(phi')``. The paper's eq. (8) prints
    ``x' = x + x cos(phi')`` (and eq. 12 drops the ``x +``); the speed ``v`` is meant.
    """
    phi_next = wrap_angle(phi + dphi)
    return x + speed * np.cos(phi_next), y + speed * np.sin(phi_next), phi_next
