"""Exact batched ray casting on the padded collision raster (compiled with numba).

A ray from ``(x, y)`` along ``phi`` reads the distance to the first point it shares with an obstacle or off-map
square, under the collision semantics of :mod:`usvnav.maps.geometry` (closed unit squares, tolerance
:data:`usvnav.maps.geometry.EPS`): the range at which a straight move along the ray would start to collide. Far
from land the ray jumps by the raster's per-cell lower bound on the obstacle distance; near land it walks from
grid line to grid line and tests the (at most four) squares whose closure holds each crossing point, so no
corner or edge contact is missed. The readings are exact, not sampled: ``tests/test_generalist.py`` checks them
against a bisection on the exact segment test.

Each step of a ray depends on the one before (where it is decides how far it jumps), so one ray at a time
leaves the processor waiting on every lookup; the fans and the shield march :data:`LANES` rays in lockstep
(:func:`_cast_group`), whose steps overlap, each lane taking the next ray of the list as soon as its own ends
(the rays of one fan take from 1 to dozens of steps: lanes that waited for the slowest of their group of four
idled; ``benchmarks/generalist_env_throughput.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

LAND = 255
"""The value of an obstacle cell in the ray table (water cells hold their jump, 0..254 px)."""
LANES = 4
"""Rays marched in lockstep by :func:`_cast_group`."""


@njit(cache=True, nogil=True, inline="always")
def _next_crossing(p: float, d: float, eps: float) -> float:
    """Distance along the ray (unit direction component ``d``) from coordinate ``p`` to the next integer grid
    line ahead, skipping one within ``eps``; ``inf`` for a component within 1e-12 of 0 (the ray runs along the
    grid lines). Mirrored to the positive direction: one formula for both signs."""
    if abs(d) <= 1e-12:
        return math.inf
    q = p if d > 0.0 else -p
    line = math.floor(q) + 1.0
    if line - q <= eps:
        line += 1.0
    return (line - q) / abs(d)


@njit(cache=True, nogil=True, inline="always")
def _march(
    table: NDArray[np.uint8], pad: int, x0: float, y0: float, c: float, s: float, t: float, max_range: float, eps: float
) -> tuple[float, bool]:
    """One step of the ray from ``(x0, y0)`` along ``(c, s)`` at range ``t``: ``(t, done)``. Far from land it
    jumps by the cell's lower bound on the obstacle distance; near land (a cell whose bound is below 1 px) it
    stops if the point lies in the closure of an obstacle square (the at most four squares within ``eps`` of
    it), else goes on to the next grid line. The point lies inside the padding's first ring (see
    :func:`_enters`)."""
    px, py = x0 + t * c, y0 + t * s
    jump = table[int(math.floor(py)) + pad, int(math.floor(px)) + pad]
    if jump == LAND or jump < 1:
        x_lo, x_hi = int(math.floor(px - eps)) + pad, int(math.floor(px + eps)) + pad
        y_lo, y_hi = int(math.floor(py - eps)) + pad, int(math.floor(py + eps)) + pad
        if (
            table[y_lo, x_lo] == LAND or table[y_lo, x_hi] == LAND or table[y_hi, x_lo] == LAND
            or table[y_hi, x_hi] == LAND
        ):  # fmt: skip
            return t, True
        t += min(_next_crossing(px, c, eps), _next_crossing(py, s, eps))
    else:
        t += float(jump)
    if t >= max_range:
        return max_range, True
    return t, False


@njit(cache=True, nogil=True, inline="always")
def _enters(table: NDArray[np.uint8], pad: int, x0: float, y0: float) -> bool:
    """Whether a ray from ``(x0, y0)`` has any range: the point is finite and its cell a water cell of the padded
    grid (a point off the grid lies in its obstacle padding, one on land touches it: range 0). From a water
    cell a ray never leaves the padding's first ring (jumps stay clear of obstacles, walks stop on touching
    one), so the march needs no clipping."""
    if not (math.isfinite(x0) and math.isfinite(y0)):
        return False
    h, w = table.shape
    ix, iy = int(math.floor(x0)) + pad, int(math.floor(y0)) + pad
    return 0 <= ix < w and 0 <= iy < h and table[iy, ix] != LAND


@njit(cache=True, nogil=True)
def _cast(
    table: NDArray[np.uint8], pad: int, x0: float, y0: float, c: float, s: float, max_range: float, eps: float
) -> float:
    """The range of one ray from ``(x0, y0)`` along the unit direction ``(c, s)``."""
    if not _enters(table, pad, x0, y0):
        return 0.0
    t, done = 0.0, False
    while not done:
        t, done = _march(table, pad, x0, y0, c, s, t, max_range, eps)
    return t


@njit(cache=True, nogil=True)
def _cast_group(
    table: NDArray[np.uint8],
    pad: int,
    x0: float,
    y0: float,
    c: NDArray[np.float64],
    s: NDArray[np.float64],
    max_range: float,
    eps: float,
    out: NDArray[np.float64],
    enough: float = math.inf,
) -> None:
    """``out[j]`` = the range of the ray along ``(c[j], s[j])`` from ``(x0, y0)``, for every ``j`` (the same
    numbers as :func:`_cast` on each): :data:`LANES` rays marched in lockstep, each lane taking the next ray of
    the list as soon as its own ends, so no lane idles until the list runs out. With ``enough`` it stops as
    soon as one ray is known to reach beyond it; the others' ``out`` are then lower bounds (0 if not begun)."""
    n = c.size
    out[:n] = 0.0
    if n == 0 or not _enters(table, pad, x0, y0):
        return
    last = n - 1
    k0, k1, k2, k3 = 0, min(1, last), min(2, last), min(3, last)
    a0, a1, a2, a3 = True, n > 1, n > 2, n > 3
    c0, s0, c1, s1, c2, s2, c3, s3 = c[k0], s[k0], c[k1], s[k1], c[k2], s[k2], c[k3], s[k3]
    t0 = t1 = t2 = t3 = 0.0
    nxt = LANES
    while a0 or a1 or a2 or a3:  # the lanes written out: numba keeps their state in registers
        if a0:
            t0, done = _march(table, pad, x0, y0, c0, s0, t0, max_range, eps)
            if done:
                out[k0] = t0
                if t0 > enough:
                    return
                a0 = nxt < n
                if a0:
                    k0, nxt, t0 = nxt, nxt + 1, 0.0
                    c0, s0 = c[k0], s[k0]
        if a1:
            t1, done = _march(table, pad, x0, y0, c1, s1, t1, max_range, eps)
            if done:
                out[k1] = t1
                if t1 > enough:
                    return
                a1 = nxt < n
                if a1:
                    k1, nxt, t1 = nxt, nxt + 1, 0.0
                    c1, s1 = c[k1], s[k1]
        if a2:
            t2, done = _march(table, pad, x0, y0, c2, s2, t2, max_range, eps)
            if done:
                out[k2] = t2
                if t2 > enough:
                    return
                a2 = nxt < n
                if a2:
                    k2, nxt, t2 = nxt, nxt + 1, 0.0
                    c2, s2 = c[k2], s[k2]
        if a3:
            t3, done = _march(table, pad, x0, y0, c3, s3, t3, max_range, eps)
            if done:
                out[k3] = t3
                if t3 > enough:
                    return
                a3 = nxt < n
                if a3:
                    k3, nxt, t3 = nxt, nxt + 1, 0.0
                    c3, s3 = c[k3], s[k3]


def _cast_each(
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


cast_rays = njit(cache=True, nogil=True, parallel=True)(_cast_each)
"""The rays over the cores (numba's thread pool)."""
cast_rays_serial = njit(cache=True, nogil=True)(_cast_each)
"""The same on the calling thread: for the few rays of one env step (a thread pool's start-up costs more than they
do, and more still with other processes on the cores)."""


@njit(cache=True, nogil=True)
def _keeps_clear(
    table: NDArray[np.uint8],
    pad: int,
    x: float,
    y: float,
    ch: float,
    sh: float,
    v: float,
    ct: NDArray[np.float64],
    st: NDArray[np.float64],
    rank: NDArray[np.int64],
    straight_first: NDArray[np.int64],
    depth: int,
    eps: float,
    c: NDArray[np.float64],
    s: NDArray[np.float64],
    r: NDArray[np.float64],
) -> bool:
    """Whether some sequence of ``depth`` moves of length ``v`` (each a heading change of cosine and sine
    ``ct``, ``st``, then a straight move) from the point ``(x, y)`` heading ``(ch, sh)`` stays clear: the first
    move's turns cast in the order ``rank`` (turn indices; the march stops at the first that can sail straight on
    for the rest), then the deeper moves from the poses those reach, straight on first (``straight_first``). A
    move whose end lies on land is blocked without casting. ``c``, ``s``, ``r`` are scratch of ``rank.size``
    floats."""
    h_max, w_max = table.shape
    n = 0  # the turns whose move does not end on land
    for m in rank:
        cq, sq = ch * ct[m] - sh * st[m], sh * ct[m] + ch * st[m]
        ix, iy = int(math.floor(x + v * cq)) + pad, int(math.floor(y + v * sq)) + pad
        if 0 <= ix < w_max and 0 <= iy < h_max and table[iy, ix] != LAND:
            c[n], s[n] = cq, sq
            n += 1
    if n == 0:
        return False
    _cast_group(table, pad, x, y, c[:n], s[:n], depth * v + 1.0, eps, r, depth * v)
    for q in range(n):
        if r[q] > depth * v:  # straight on for the rest stays clear
            return True
    if depth < 2:
        return False
    c2, s2, r2 = np.empty(rank.size), np.empty(rank.size), np.empty(rank.size)
    for q in range(n):  # every range is exact here: no ray reached beyond depth * v
        if r[q] > v and _keeps_clear(
            table, pad, x + v * c[q], y + v * s[q], c[q], s[q], v, ct, st, straight_first, straight_first,
            depth - 1, eps, c2, s2, r2,
        ):  # fmt: skip
            return True
    return False


@njit(cache=True, nogil=True)
def _rank_by(score: NDArray[np.float64], rank: NDArray[np.int64]) -> None:
    """``rank`` = the indices of ``score`` from highest to lowest (ties: lower index first; insertion sort of a
    dozen numbers, no allocation)."""
    for k in range(score.size):
        m = k
        while m > 0 and score[rank[m - 1]] < score[k]:
            rank[m] = rank[m - 1]
            m -= 1
        rank[m] = k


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
    straight_first: NDArray[np.int64],
    nearest: NDArray[np.int64],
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
    move reaches, the turns are tried best first by the range the vessel sensed nearest to the heading they sail
    (``nearest[k, m]``: the ray of the fan, without one the turn, for turn ``k`` then turn ``m``), deeper
    straight on first (``straight_first``: turn indices). Directions by the angle-addition formulas, one cos and
    sin per vessel (the shield's deeper moves too); rays marched :data:`LANES` at a time (:func:`_cast_group`)."""
    ca, sa = np.cos(angles), np.sin(angles)
    ct, st = np.cos(turns), np.sin(turns)
    n_turns, width = turns.size, max(angles.size, turns.size)
    dirs = np.empty((x.size, 2, width))
    work = np.empty((x.size, 4, max(n_turns, LANES)))
    ranks = np.empty((x.size, n_turns), np.int64)
    for i in prange(x.size):
        cp, sp = math.cos(phi[i]), math.sin(phi[i])
        c, s = dirs[i, 0], dirs[i, 1]
        for j in range(angles.size):
            c[j], s[j] = cp * ca[j] - sp * sa[j], sp * ca[j] + cp * sa[j]
        _cast_group(table, pad, x[i], y[i], c[: angles.size], s[: angles.size], sensor_range, eps, rays[i])
        v = speed[i]
        lookahead = max(depth, 1)
        cap = lookahead * v + 1.0
        n = 0  # the turns without a ray of the fan that reaches far enough: cast here
        for k in range(n_turns):
            j = ray_of_turn[k]
            if j >= 0 and cap <= sensor_range:
                reach[i, k] = min(rays[i, j], cap)
            else:
                ranks[i, n] = k
                c[n], s[n] = cp * ct[k] - sp * st[k], sp * ct[k] + cp * st[k]
                n += 1
        _cast_group(table, pad, x[i], y[i], c[:n], s[:n], cap, eps, work[i, 0])
        for q in range(n):
            reach[i, ranks[i, q]] = work[i, 0, q]
        for k in range(n_turns):
            keep[i, k] = depth > 0 and reach[i, k] > depth * v
        if depth < 2:
            continue
        score, rank = work[i, 0, :n_turns], ranks[i]
        sensed = rays[i] if angles.size else reach[i]
        for k in range(n_turns):
            r = reach[i, k]
            if keep[i, k] or r <= v:
                continue
            for m in range(n_turns):
                score[m] = sensed[nearest[k, m]]
            _rank_by(score, rank)
            c0, s0 = cp * ct[k] - sp * st[k], sp * ct[k] + cp * st[k]
            keep[i, k] = _keeps_clear(
                table, pad, x[i] + v * c0, y[i] + v * s0, c0, s0, v, ct, st, rank, straight_first, depth - 1, eps,
                work[i, 1], work[i, 2], work[i, 3],
            )  # fmt: skip
