"""Brute-force references for the geometry tests: exact rational arithmetic, and dense sampling."""

from __future__ import annotations

from fractions import Fraction

import numpy as np


def segment_touches_square(x0, y0, x1, y1, sx: int, sy: int) -> bool:
    """Exact (rational) test: does the closed segment meet the closed unit square [sx, sx+1] x [sy, sy+1]?"""
    x0, y0, x1, y1 = (Fraction(v) for v in (x0, y0, x1, y1))
    t_lo, t_hi = Fraction(0), Fraction(1)
    for p0, p1, lo in ((x0, x1, sx), (y0, y1, sy)):
        d = p1 - p0
        lo_b, hi_b = Fraction(lo), Fraction(lo + 1)
        if d == 0:
            if p0 < lo_b or p0 > hi_b:
                return False
            continue
        ta, tb = (lo_b - p0) / d, (hi_b - p0) / d
        t_lo = max(t_lo, min(ta, tb))
        t_hi = min(t_hi, max(ta, tb))
    return t_lo <= t_hi


def blocked_exact(occ: np.ndarray, x0, y0, x1, y1) -> bool:
    """Every obstacle or off-map cell near the segment's bounding box, tested exactly."""
    h, w = occ.shape
    lo_x, hi_x = int(np.floor(min(x0, x1))) - 1, int(np.floor(max(x0, x1))) + 1
    lo_y, hi_y = int(np.floor(min(y0, y1))) - 1, int(np.floor(max(y0, y1))) + 1
    for sy in range(lo_y, hi_y + 1):
        for sx in range(lo_x, hi_x + 1):
            solid = not (0 <= sx < w and 0 <= sy < h) or bool(occ[sy, sx])
            if solid and segment_touches_square(x0, y0, x1, y1, sx, sy):
                return True
    return False


def blocked_sampled(occ: np.ndarray, x0, y0, x1, y1, samples_per_px: int = 64) -> bool:
    """Dense sampling: True when a sample point falls in an obstacle or off-map cell (half-open cells)."""
    h, w = occ.shape
    n = int(np.ceil(np.hypot(x1 - x0, y1 - y0) * samples_per_px)) + 2
    t = np.linspace(0.0, 1.0, n)
    xs, ys = x0 + (x1 - x0) * t, y0 + (y1 - y0) * t
    off = (xs < 0) | (xs >= w) | (ys < 0) | (ys >= h)
    ix = np.clip(np.floor(xs).astype(int), 0, w - 1)
    iy = np.clip(np.floor(ys).astype(int), 0, h - 1)
    return bool((off | occ[iy, ix]).any())
