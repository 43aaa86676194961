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


def rigid_formation_path_steps(grid, speed: float, offsets, max_steps: int = 60):
    """Breadth-first search over every heading sequence of a rigid formation (all vessels turn together by
    -10, 0 or +10 deg per step, the fixed-shape optimum): the fewest steps to the goal area, or None when no
    collision-free sequence exists. States are merged on a 4 px / 5 deg lattice to keep the frontier small."""
    from usvnav.maps.geometry import CollisionRaster, segment_hits_box

    raster = CollisionRaster.build(grid)
    pts = np.array([[0.0, 0.0], *offsets])
    s = grid.scenario
    frontier = np.array([[s.start[0], s.start[1], s.start[2]]])
    turns = np.deg2rad([-10.0, 0.0, 10.0])
    for t in range(max_steps):
        phi = (frontier[:, 2:3] + turns).ravel()
        x0, y0 = np.repeat(frontier[:, 0], 3), np.repeat(frontier[:, 1], 3)
        x1, y1 = x0 + speed * np.cos(phi), y0 + speed * np.sin(phi)
        ok = np.ones(x1.size, bool)
        for ox, oy in pts:
            blocked, _ = raster.move_checks(x0 + ox, y0 + oy, x1 + ox, y1 + oy)
            ok &= ~blocked
        if (segment_hits_box(x0, y0, x1, y1, s.goal[0], s.goal[1], s.goal_half) & ok).any():
            return t + 1
        frontier = np.stack([x1, y1, phi], 1)[ok]
        if frontier.size == 0:
            return None
        key = (
            np.round(frontier[:, 0] / 4).astype(np.int64) * 1_000_000
            + np.round(frontier[:, 1] / 4).astype(np.int64) * 1000
            + np.round(np.rad2deg(frontier[:, 2]) / 5).astype(np.int64)
        )
        frontier = frontier[np.unique(key, return_index=True)[1]]
    return None
