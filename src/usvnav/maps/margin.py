"""A safety margin from land, exactly: the water that keeps ``clearance`` px from every land (and off-map) square,
as a finer raster every planner plans on, and the exact distance from a route to land.

The margin zone is drawn on a raster :data:`SCALE` times finer than the map (cells of 1/4 px): a fine cell is
blocked iff some point of its closed square is nearer than ``clearance`` to a land square or the map's edge
(computed exactly, square to square, by :func:`_stamp_margin`). A segment that touches no blocked fine square
therefore keeps at least ``clearance`` from land along its whole length (the exact segment test of
:class:`usvnav.maps.geometry.CollisionRaster` on the fine raster), and gives away at most one fine cell's
diagonal (sqrt(2) / 4 = 0.35 px at the default :data:`SCALE`) to the margin's rasterisation.
:class:`ScaledRaster` answers the queries of a :class:`~usvnav.maps.geometry.CollisionRaster` (segment test,
range rays, the shield's lookahead) in the map's own px on that fine raster, so the generalist, its shield and its
lookahead sail the margin unchanged.

:func:`segment_clearances` is the independent yardstick: the exact distance from each segment of a polyline to
the nearest land square or the map's edge (a k-d tree of the land squares on the coast, then the exact
segment-to-square distance), used for every route's ``min_clearance`` metric.
"""

from __future__ import annotations

import functools
import math
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy import ndimage

from usvnav.maps.geometry import CollisionRaster
from usvnav.maps.grid import OccupancyGrid

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

SCALE = 4
"""Fine cells per map px of the margin raster (fewer on maps so large that 16 fine cells a px would pass
:data:`MAX_FINE_CELLS`)."""
MAX_FINE_CELLS = 64_000_000
"""Most cells of a margin raster (a 2,000 x 2,000 px map at 4 per px)."""
_MARGINS: weakref.WeakKeyDictionary[OccupancyGrid, dict[float, MarginMap]] = weakref.WeakKeyDictionary()


@njit(cache=True)
def _stamp_margin(coast_x: NDArray[np.int64], coast_y: NDArray[np.int64], clearance: float, k: int,
                  out: NDArray[np.bool_]) -> None:  # fmt: skip
    """Block every fine cell (``out``, (H k, W k)) whose closed square lies nearer than ``clearance`` px to one of
    the land squares ``[cx, cx + 1] x [cy, cy + 1]``: the square-to-square distance, exact."""
    h, w = out.shape
    reach = clearance + 1.0
    c2 = clearance * clearance
    for i in range(coast_x.size):
        cx, cy = float(coast_x[i]), float(coast_y[i])
        fx0, fx1 = max(int(math.floor((cx - reach) * k)), 0), min(int(math.ceil((cx + reach) * k)), w)
        fy0, fy1 = max(int(math.floor((cy - reach) * k)), 0), min(int(math.ceil((cy + reach) * k)), h)
        for fy in range(fy0, fy1):
            gy = max(0.0, cy - (fy + 1) / k, fy / k - (cy + 1.0))
            if gy * gy >= c2:
                continue
            for fx in range(fx0, fx1):
                if out[fy, fx]:
                    continue
                gx = max(0.0, cx - (fx + 1) / k, fx / k - (cx + 1.0))
                if gx * gx + gy * gy < c2:
                    out[fy, fx] = True


def coast_cells(occ: BoolArray) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(x, y) of the land cells with a water cell beside them (4-neighbours): the only land squares a point on the
    water can be nearest to."""
    water = ~occ
    near_water = ndimage.binary_dilation(water, structure=ndimage.generate_binary_structure(2, 1))
    cy, cx = np.nonzero(occ & near_water)
    return cx.astype(np.int64), cy.astype(np.int64)


def scale_for(grid: OccupancyGrid) -> int:
    """Fine cells per px of ``grid``'s margin raster: :data:`SCALE`, fewer on very large maps."""
    return scale_for_size(grid.width, grid.height)


def scale_for_size(width: int, height: int) -> int:
    """Fine cells per px of the margin raster of a ``width`` x ``height`` px map (:func:`scale_for`)."""
    k = SCALE
    while k > 1 and width * height * k * k > MAX_FINE_CELLS:
        k -= 1
    return k


def margin_occupancy(grid: OccupancyGrid, clearance_px: float, scale: int) -> BoolArray:
    """(H k, W k) the fine cells nearer than ``clearance_px`` to land or to the map's edge (see the module
    docstring); land's own fine cells included."""
    k = int(scale)
    h, w = grid.height * k, grid.width * k
    out = np.kron(grid.occ, np.ones((k, k), bool))
    cx, cy = coast_cells(grid.occ)
    _stamp_margin(cx, cy, float(clearance_px), k, out)
    lo = np.arange(w) / k  # a fine square's distance to the edge x = 0 is its left side, to x = W its right
    out[:, (lo < clearance_px) | (grid.width - (lo + 1.0 / k) < clearance_px)] = True
    lo_y = np.arange(h) / k
    out[(lo_y < clearance_px) | (grid.height - (lo_y + 1.0 / k) < clearance_px), :] = True
    return out


@dataclass(frozen=True, eq=False)
class ScaledRaster:
    """The queries of :class:`~usvnav.maps.geometry.CollisionRaster` in a map's px, answered on a raster ``scale``
    times finer (the margin raster): coordinates go in shifted by ``-offset`` (px: the map's corner in the frame
    the caller speaks, e.g. an atlas of one map) and multiplied by ``scale``; lengths go in multiplied, come out
    divided."""

    fine: CollisionRaster
    scale: int
    offset: tuple[float, float] = (0.0, 0.0)

    def shifted(self, dx: float, dy: float) -> ScaledRaster:
        """The same raster for callers whose frame has the map's corner at ``(dx, dy)``."""
        return ScaledRaster(self.fine, self.scale, (self.offset[0] + dx, self.offset[1] + dy))

    def _xy(self, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        k, (ox, oy) = self.scale, self.offset
        return (np.asarray(x, np.float64) - ox) * k, (np.asarray(y, np.float64) - oy) * k

    def point_blocked(self, x: FloatArray, y: FloatArray) -> BoolArray:
        return self.fine.point_blocked(*self._xy(x, y))

    def segment_blocked(self, x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray) -> BoolArray:
        (a, b), (c, d) = self._xy(x0, y0), self._xy(x1, y1)
        return self.fine.segment_blocked(a, b, c, d)

    def move_checks(
        self, x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray
    ) -> tuple[BoolArray, BoolArray]:
        (a, b), (c, d) = self._xy(x0, y0), self._xy(x1, y1)
        return self.fine.move_checks(a, b, c, d)

    def exact_ray_ranges(self, x: FloatArray, y: FloatArray, phi: FloatArray, max_range: float) -> FloatArray:
        k = self.scale
        return self.fine.exact_ray_ranges(*self._xy(x, y), phi, max_range * k) / k

    def sense(
        self, x: FloatArray, y: FloatArray, phi: FloatArray, speed: FloatArray, angles: FloatArray,
        sensor_range: float, turns: FloatArray, depth: int,
    ) -> tuple[FloatArray, BoolArray, FloatArray]:  # fmt: skip
        k = self.scale
        fx, fy = self._xy(x, y)
        rays, keep, reach = self.fine.sense(fx, fy, phi, np.asarray(speed) * k, angles, sensor_range * k, turns, depth)
        return rays / k, keep, reach / k


@dataclass(frozen=True, eq=False)
class MarginMap:
    """The water of :attr:`grid` that keeps ``clearance_px`` from land, on a raster ``scale`` times finer."""

    grid_ref: weakref.ref[OccupancyGrid]
    """The map, weakly: the cache of margins is keyed by it (a strong reference would keep both alive for ever)."""
    clearance_px: float
    scale: int
    occ: BoolArray
    """(H scale, W scale) blocked fine cells (:func:`margin_occupancy`)."""

    @staticmethod
    def build(grid: OccupancyGrid, clearance_px: float) -> MarginMap:
        """The margin of ``grid`` (built once per grid and clearance, then shared)."""
        if not (math.isfinite(clearance_px) and clearance_px > 0):
            raise ValueError(f"a margin must be a positive number of px, got {clearance_px}")
        per_grid = _MARGINS.setdefault(grid, {})
        if clearance_px not in per_grid:
            k = scale_for(grid)
            occ = margin_occupancy(grid, clearance_px, k)
            per_grid[clearance_px] = MarginMap(weakref.ref(grid), float(clearance_px), k, occ)
        return per_grid[clearance_px]

    @property
    def grid(self) -> OccupancyGrid:
        grid = self.grid_ref()
        if grid is None:
            raise ReferenceError("the map of this margin no longer exists")
        return grid

    @functools.cached_property
    def fine_grid(self) -> OccupancyGrid:
        """The fine raster as a grid (1 fine cell = 1 px of it; everything blocked if no water keeps the margin)."""
        occ = self.occ if not self.occ.all() else self.occ.copy()
        if occ.all():
            occ[0, 0] = False  # a grid needs some water; every route still fails on it
        return OccupancyGrid(occ, f"margin-{self.clearance_px:g}px")

    @functools.cached_property
    def raster(self) -> ScaledRaster:
        """The exact segment test, rays and shield of the margin, in the map's px."""
        return ScaledRaster(CollisionRaster.build(self.fine_grid, 0), self.scale)

    def free(self, x: FloatArray, y: FloatArray) -> BoolArray:
        """Whether each point (map px) lies outside the margin zone."""
        k = self.scale
        ix = np.floor(np.asarray(x, np.float64) * k).astype(np.int64)
        iy = np.floor(np.asarray(y, np.float64) * k).astype(np.int64)
        h, w = self.occ.shape
        inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        out: BoolArray = inside & ~self.occ[np.clip(iy, 0, h - 1), np.clip(ix, 0, w - 1)]
        return out


# ------------------------------------------------------------------------------------------ exact clearance
def _segment_square_distance(
    ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray, sx: FloatArray, sy: FloatArray
) -> FloatArray:
    """Distance from segments ``a``-``b`` to the unit squares with lower-left corners ``s`` (all broadcast), for
    segments that do not meet the squares: the least of the end points' distances to the square and the square's
    corners' distances to the segment (two disjoint convex polygons are nearest at a vertex of one)."""

    def point_square(px: FloatArray, py: FloatArray) -> FloatArray:
        dx = np.maximum(np.maximum(sx - px, px - (sx + 1.0)), 0.0)
        dy = np.maximum(np.maximum(sy - py, py - (sy + 1.0)), 0.0)
        return np.hypot(dx, dy)

    best = np.minimum(point_square(ax, ay), point_square(bx, by))
    ux, uy = bx - ax, by - ay
    length2 = ux * ux + uy * uy
    for ox, oy in ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)):
        cx, cy = sx + ox, sy + oy
        t = np.clip(np.divide((cx - ax) * ux + (cy - ay) * uy, length2, out=np.zeros_like(length2 * cx),
                              where=length2 > 0), 0.0, 1.0)  # fmt: skip
        best = np.minimum(best, np.hypot(ax + t * ux - cx, ay + t * uy - cy))
    return best


@functools.lru_cache(maxsize=8)
def _coast_tree(grid: OccupancyGrid) -> tuple[Any, FloatArray]:
    from scipy.spatial import cKDTree

    cx, cy = coast_cells(grid.occ)
    corners = np.column_stack([cx, cy]).astype(np.float64)
    return cKDTree(corners + 0.5) if corners.size else None, corners


def segment_clearances(grid: OccupancyGrid, xy: FloatArray) -> FloatArray:
    """(K - 1,) the exact distance (px) from each segment of the polyline ``xy`` (K, 2) to the nearest land square
    or the map's edge (0 where it touches land or leaves the map); (1,) the point's own for a single point."""
    xy = np.asarray(xy, np.float64)
    if len(xy) == 1:
        xy = np.concatenate([xy, xy])
    a, b = xy[:-1], xy[1:]
    raster = CollisionRaster.build(grid, 0)
    touches = raster.segment_blocked(a[:, 0], a[:, 1], b[:, 0], b[:, 1])
    edge = np.minimum.reduce([a[:, 0], b[:, 0], a[:, 1], b[:, 1], grid.width - np.maximum(a[:, 0], b[:, 0]),
                              grid.height - np.maximum(a[:, 1], b[:, 1])])  # fmt: skip
    out = np.where(touches, 0.0, np.maximum(edge, 0.0))
    tree, corners = _coast_tree(grid)
    todo = np.flatnonzero(~touches)
    if tree is None or todo.size == 0:
        return out
    # samples 0.5 px apart on every segment (each point of it within 0.25 px of one), all in one query
    n = np.maximum(np.ceil(np.hypot(*(b[todo] - a[todo]).T) * 2).astype(np.int64), 1) + 1
    seg = np.repeat(todo, n)
    t = np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n)
    pts = a[seg] + (b[seg] - a[seg]) * (t / np.repeat(n - 1, n))[:, None]
    nearest = np.asarray(tree.query(pts)[0])
    upper = out.copy()  # a centre's distance bounds its square's from above
    np.minimum.at(upper, seg, nearest)
    lists = tree.query_ball_point(pts, upper[seg] + 0.25 + math.sqrt(0.5) + 1e-9)
    counts = np.fromiter((len(c) for c in lists), np.int64, len(lists))
    if counts.sum() == 0:
        return out
    pair = np.unique(np.repeat(seg, counts) * len(corners) + np.concatenate([c for c in lists if c]).astype(np.int64))
    ps, pc = np.divmod(pair, len(corners))
    d = _segment_square_distance(a[ps, 0], a[ps, 1], b[ps, 0], b[ps, 1], corners[pc, 0], corners[pc, 1])
    np.minimum.at(out, ps, d)
    return out


def route_clearance(grid: OccupancyGrid, xy: FloatArray) -> float:
    """The least exact distance (px) from the polyline ``xy`` to land or the map's edge (:func:`segment_clearances`)."""
    return float(segment_clearances(grid, xy).min())
