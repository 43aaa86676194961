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


@njit(cache=True, nogil=True)
def _keeps_clear(
    table: NDArray[np.uint8],
    pad: int,
    x: float,
    y: float,
    phi: float,
    v: float,
    turns: NDArray[np.float64],
    depth: int,
    eps: float,
) -> bool:
    """Whether some sequence of ``depth`` moves of length ``v`` (each a heading change in ``turns``, then a
    straight move) from the pose stays clear. Depth first with early exit; ``turns`` is tried in its order."""
    for k in range(turns.size):
        heading = phi + turns[k]
        c, s = math.cos(heading), math.sin(heading)
        r = _cast(table, pad, x, y, c, s, depth * v + 1.0, eps)
        if r > depth * v:  # straight on for the rest stays clear
            return True
        if r > v and depth > 1 and _keeps_clear(table, pad, x + v * c, y + v * s, heading, v, turns, depth - 1, eps):
            return True
    return False


@njit(cache=True, nogil=True)
def _settle(
    table: NDArray[np.uint8],
    pad: int,
    x: float,
    y: float,
    heading: float,
    v: float,
    turns: NDArray[np.float64],
    order: NDArray[np.float64],
    score: NDArray[np.float64],
    depth: int,
    eps: float,
) -> bool:
    """:func:`_keeps_clear` from the pose a first move reached, with that pose's turns tried best ``score``
    first (the range the first pose's fan saw along the same heading): usually an early try settles it.
    ``score`` is used up (tried turns are set to -inf)."""
    for _ in range(turns.size):
        k = 0  # the best untried turn (no allocation in the hot loop)
        for m in range(1, turns.size):
            if score[m] > score[k]:
                k = m
        score[k] = -math.inf
        h = heading + turns[k]
        c, s = math.cos(h), math.sin(h)
        r = _cast(table, pad, x, y, c, s, depth * v + 1.0, eps)
        if r > depth * v:
            return True
        if r > v and depth > 1 and _keeps_clear(table, pad, x + v * c, y + v * s, h, v, order, depth - 1, eps):
            return True
    return False


@njit(cache=True, nogil=True, parallel=True)
def sense_fans(
    table: NDArray[np.uint8],
    pad: int,
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    phi: NDArray[np.float64],
    speed: NDArray[np.float64],
    angles: NDArray[np.float64],
    sensor_range: float,
    turns: NDArray[np.float64],
    ray_of_turn: NDArray[np.int64],
    order: NDArray[np.float64],
    same_heading: NDArray[np.int64],
    depth: int,
    eps: float,
    rays: NDArray[np.float64],
    keep: NDArray[np.bool_],
    reach: NDArray[np.float64],
) -> None:
    """A range-sensor fan and a shield's lookahead in one pass per vessel.

    ``rays[i, j]``: the range at bearing ``angles[j]`` relative to heading ``phi[i]``, capped at
    ``sensor_range``. For each heading change ``turns[k]``: ``reach[i, k]`` the range along the new heading
    capped at ``max(depth, 1) * speed[i] + 1`` (read off the fan where ``ray_of_turn[k]`` names a ray of the
    same bearing and the fan reaches that far: the same number), and with ``depth`` > 0 ``keep[i, k]``: whether
    turning by it and moving ``speed[i]`` starts a sequence of ``depth`` clear moves. From the pose the first
    move reaches, the turns are tried best first by the range the fan saw along the same heading
    (``same_heading[k, m]``: the turn of the fan whose heading turn ``k`` then turn ``m`` sail, or -1), deeper
    in ``order``. Directions by the angle-addition formulas, one cos and sin per vessel."""
    ca, sa = np.cos(angles), np.sin(angles)
    ct, st = np.cos(turns), np.sin(turns)
    score_rows = np.empty((x.size, turns.size))
    for i in prange(x.size):
        cp, sp = math.cos(phi[i]), math.sin(phi[i])
        for j in range(angles.size):
            c, s = cp * ca[j] - sp * sa[j], sp * ca[j] + cp * sa[j]
            rays[i, j] = _cast(table, pad, x[i], y[i], c, s, sensor_range, eps)
        v = speed[i]
        lookahead = max(depth, 1)
        cap = lookahead * v + 1.0
        for k in range(turns.size):
            c, s = cp * ct[k] - sp * st[k], sp * ct[k] + cp * st[k]
            j = ray_of_turn[k]
            r = (
                min(rays[i, j], cap)
                if j >= 0 and cap <= sensor_range
                else _cast(table, pad, x[i], y[i], c, s, cap, eps)
            )
            reach[i, k] = r
            keep[i, k] = depth > 0 and r > depth * v
        if depth < 2:
            continue
        score = score_rows[i]
        for k in range(turns.size):
            r = reach[i, k]
            if keep[i, k] or r <= v:
                continue
            for m in range(turns.size):
                score[m] = reach[i, same_heading[k, m]] if same_heading[k, m] >= 0 else -1.0
            c, s = cp * ct[k] - sp * st[k], sp * ct[k] + cp * st[k]
            h = phi[i] + turns[k]
            keep[i, k] = _settle(table, pad, x[i] + v * c, y[i] + v * s, h, v, turns, order, score, depth - 1, eps)
