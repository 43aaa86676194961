"""Exact batched ray casting on the padded collision raster (compiled with numba).

A ray from ``(x, y)`` along ``phi`` reads the distance to the first point it shares with an obstacle or off-map
square, under the collision semantics of :mod:`usvnav.maps.geometry` (closed unit squares, tolerance
:data:`usvnav.maps.geometry.EPS`): the range at which a straight move along the ray would start to collide. Far
from land the ray jumps by the raster's per-cell lower bound on the obstacle distance; near land it walks from
grid line to grid line and tests the (at most four) squares whose closure holds each crossing point, so no
corner or edge contact is missed. The readings are exact, not sampled: ``tests/test_generalist.py`` checks them
against a bisection on the exact segment test.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

LAND = 255
"""The value of an obstacle cell in the ray table (water cells hold their jump, 0..254 px)."""


@njit(cache=True, nogil=True)
def _touches(table: NDArray[np.uint8], pad: int, px: float, py: float, eps: float) -> bool:
    """Whether the point lies in the closure of an obstacle square of the padded grid (indices clipped into the
    obstacle padding, so off the map is land)."""
    h, w = table.shape
    x_lo = min(max(int(math.floor(px - eps)) + pad, 0), w - 1)
    x_hi = min(max(int(math.floor(px + eps)) + pad, 0), w - 1)
    y_lo = min(max(int(math.floor(py - eps)) + pad, 0), h - 1)
    y_hi = min(max(int(math.floor(py + eps)) + pad, 0), h - 1)
    for iy in range(y_lo, y_hi + 1):
        for ix in range(x_lo, x_hi + 1):
            if table[iy, ix] == LAND:
                return True
    return False


@njit(cache=True, nogil=True)
def _next_crossing(p: float, d: float, eps: float) -> float:
    """Parameter (distance along a unit direction component ``d``) to the next integer grid line ahead of ``p``."""
    if d > 1e-12:
        line = math.floor(p) + 1.0
        if line - p <= eps:
            line += 1.0
        return (line - p) / d
    if d < -1e-12:
        line = math.ceil(p) - 1.0
        if p - line <= eps:
            line -= 1.0
        return (line - p) / d
    return math.inf


@njit(cache=True, nogil=True)
def _cast(
    table: NDArray[np.uint8], pad: int, x0: float, y0: float, c: float, s: float, max_range: float, eps: float
) -> float:
    """The range of one ray from ``(x0, y0)`` along the unit direction ``(c, s)``."""
    if not (math.isfinite(x0) and math.isfinite(y0)):
        return 0.0
    h, w = table.shape
    t = 0.0
    while True:
        px, py = x0 + t * c, y0 + t * s
        ix = min(max(int(math.floor(px)) + pad, 0), w - 1)
        iy = min(max(int(math.floor(py)) + pad, 0), h - 1)
        jump = float(table[iy, ix])
        if jump < 1.0 or jump == LAND:  # near land: test the squares here, then on to the next grid line
            if _touches(table, pad, px, py, eps):
                return t
            jump = min(_next_crossing(px, c, eps), _next_crossing(py, s, eps))
        t += jump
        if t >= max_range:
            return max_range


@njit(cache=True, nogil=True, parallel=True)
def cast_rays(
    table: NDArray[np.uint8],
    pad: int,
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    phi: NDArray[np.float64],
    max_range: float,
    eps: float,
    out: NDArray[np.float64],
) -> None:
    """``out[k]`` = the range of ray ``k`` (see the module docstring), capped at ``max_range``. ``table`` is the
    padded grid, ``LAND`` on obstacle cells and elsewhere a lower bound (whole px) on the distance from any point
    of the cell to every obstacle square: one byte per cell, so a ray's lookups stay in cache."""
    for k in prange(x.size):
        out[k] = _cast(table, pad, x[k], y[k], math.cos(phi[k]), math.sin(phi[k]), max_range, eps)


@njit(cache=True, nogil=True, parallel=True)
def cast_fans(
    table: NDArray[np.uint8],
    pad: int,
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    phi: NDArray[np.float64],
    angles: NDArray[np.float64],
    max_range: float,
    eps: float,
    out: NDArray[np.float64],
) -> None:
    """``out[i, k]`` = the range of ray ``k`` of vessel ``i``, at bearing ``angles[k]`` relative to its heading
    ``phi[i]`` (the directions by the angle-addition formulas: one cos and sin per vessel, not per ray)."""
    ca, sa = np.cos(angles), np.sin(angles)
    for i in prange(x.size):
        cp, sp = math.cos(phi[i]), math.sin(phi[i])
        for k in range(angles.size):
            c, s = cp * ca[k] - sp * sa[k], sp * ca[k] + cp * sa[k]
            out[i, k] = _cast(table, pad, x[i], y[i], c, s, max_range, eps)
