"""Exact raster geometry, batched over N queries.

Collision semantics (used everywhere in usvnav): every obstacle cell and every cell off the map is a *closed*
unit square ``[ix, ix+1] x [iy, iy+1]``. A straight segment collides iff it has at least one point in common
with such a square, so grazing a corner or running along an edge of land counts (the conservative choice for a
vessel). Coordinates are compared with a tolerance of :data:`EPS` px, i.e. squares are inflated by 1e-9 px,
which makes the test robust to rounding and is far below any physical meaning.

The segment test is a supercover traversal written for numpy: each segment is walked along its major axis one
unit column at a time; within a column the segment spans at most three cells of the minor axis (its slope is at
most 1), so an ``(N, columns, 3)`` block of lookups covers every cell the segment touches. No sampling: a 1-px
wall can never be tunnelled through, whatever the step length. A cheap, exact pre-filter skips the traversal for
segments whose distance to every obstacle is provably positive (a chain of obstacle-free disks from a distance
transform covers them).

The safety test counts obstacle cells in a square window with a summed-area table: O(1) per query.
"""

from __future__ import annotations

import functools
import math
import weakref
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from usvnav.maps.grid import MapError, OccupancyGrid

EPS = 1e-9
"""Tolerance (px) on coordinates in the closed-square tests."""

_PAD = 2
_RASTERS: weakref.WeakKeyDictionary[OccupancyGrid, dict[int, CollisionRaster]] = weakref.WeakKeyDictionary()
_PREFILTER_SAMPLES = 5
_PARALLEL_RAYS = 4096
"""Below this many rays :meth:`CollisionRaster.exact_ray_ranges` casts them on the calling thread."""
_RAY_TABLES: weakref.WeakKeyDictionary[CollisionRaster, NDArray[np.uint8]] = weakref.WeakKeyDictionary()

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@functools.lru_cache(maxsize=32)
def _fan_plan(
    angles_bytes: bytes, turns_bytes: bytes
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """For :meth:`CollisionRaster.sense`: the sensor ray of each turn's bearing (or -1), the turns' indices
    straight on first, and for turn ``k`` then turn ``m`` the ray of the fan nearest in bearing to the heading
    they sail (without a fan: the turn nearest in bearing). Cached per fan."""
    angles, turns = np.frombuffer(angles_bytes), np.frombuffer(turns_bytes)
    same = np.column_stack([angles[None, :] == turns[:, None], np.ones(turns.size, bool)])
    ray_of_turn = np.where(same[:, :-1].any(axis=1), same.argmax(axis=1), -1).astype(np.int64)
    straight_first = np.argsort(np.abs(turns), kind="stable").astype(np.int64)
    sensed = angles if angles.size else turns
    off = (turns[:, None, None] + turns[None, :, None]) - sensed[None, None, :]
    nearest = np.abs((off + np.pi) % (2 * np.pi) - np.pi).argmin(axis=2).astype(np.int64)
    return ray_of_turn, straight_first, nearest


@dataclass(frozen=True, eq=False)
class CollisionRaster:
    """Pre-computed lookup tables of one grid for batched collision, safety and clearance queries.

    Build it once per map (``CollisionRaster.build(grid)``) and reuse it; every query is vectorised.

    Attributes:
        width, height: map size in px.
        safety_half: half-size of the safety window in cells (10 gives the paper's 21 x 21 px square).
    """

    width: int
    height: int
    safety_half: int
    _flat: NDArray[np.bool_]  # padded occupancy, then its transpose, raveled
    _wp: int
    _hp: int
    _sat: NDArray[np.int32]
    _lower_bound: FloatArray  # padded, per cell: a lower bound on the distance from any point in it to obstacles
    _edt_idx: NDArray[np.intp]  # nearest obstacle cell (padded indices) of every padded cell
    _unsafe_flat: NDArray[np.bool_]  # padded, raveled: the safety window of this cell holds an obstacle

    @staticmethod
    def build(grid: OccupancyGrid, safety_half: int = 10) -> CollisionRaster:
        """The tables of ``grid``; built once per (grid, safety_half) and shared (grids are immutable)."""
        if safety_half < 0:
            raise ValueError(f"safety_half must be >= 0, got {safety_half}")
        per_grid = _RASTERS.setdefault(grid, {})
        if safety_half not in per_grid:
            per_grid[safety_half] = CollisionRaster._build(grid, safety_half)
        return per_grid[safety_half]

    @staticmethod
    def grown(grid: OccupancyGrid, px: int) -> CollisionRaster:
        """The collision raster of ``grid`` with every land cell grown by ``px`` cells each way (off the map is
        land; no safety window): a point clear of it is at least ``px`` from the original land."""
        size = 2 * px + 1
        occ = ndimage.binary_dilation(grid.occ, structure=np.ones((size, size), bool), border_value=1)
        return CollisionRaster.build(OccupancyGrid(occ, f"{grid.name}-grown-{px}"), 0)

    @staticmethod
    def _build(grid: OccupancyGrid, safety_half: int) -> CollisionRaster:
        occ = grid.occ
        h, w = occ.shape
        padded = np.pad(occ, _PAD, constant_values=True)
        flat = np.concatenate([padded.ravel(), np.ascontiguousarray(padded.T).ravel()])
        sp = np.pad(occ, safety_half, constant_values=True).astype(np.int32)
        sat = np.zeros((sp.shape[0] + 1, sp.shape[1] + 1), np.int32)
        sat[1:, 1:] = sp.cumsum(0).cumsum(1)
        # Distance between the centres of a cell and of its nearest obstacle cell; any point of the cell is at
        # least that minus sqrt(2) away from every point of every obstacle square (triangle inequality).
        edt, idx = ndimage.distance_transform_edt(~padded, return_indices=True)
        lower = edt - math.sqrt(2.0) - 1e-6
        # The summed-area table answered for every cell at once: a query is then a single gather.
        k = 2 * safety_half + 1
        counts = sat[k:, k:] - sat[:-k, k:] - sat[k:, :-k] + sat[:-k, :-k]
        unsafe = np.ones_like(padded)
        unsafe[_PAD : _PAD + h, _PAD : _PAD + w] = counts > 0
        return CollisionRaster(
            w, h, safety_half, flat, padded.shape[1], padded.shape[0], sat, lower, idx, unsafe.ravel()
        )

    # ------------------------------------------------------------------ points
    def _cell(self, x: FloatArray, y: FloatArray) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Padded (row, col) of the cell containing each point, clipped into the obstacle padding."""
        ix = np.clip(np.floor(x), -_PAD, self.width + _PAD - 1).astype(np.intp) + _PAD
        iy = np.clip(np.floor(y), -_PAD, self.height + _PAD - 1).astype(np.intp) + _PAD
        return iy, ix

    def _index(self, x: FloatArray, y: FloatArray) -> NDArray[np.intp]:
        """Flat index into the padded tables of the cell containing each (finite) point."""
        ix = np.clip(np.floor(x), -_PAD, self.width + _PAD - 1).astype(np.intp)
        iy = np.clip(np.floor(y), -_PAD, self.height + _PAD - 1).astype(np.intp)
        iy += _PAD
        iy *= self._wp
        iy += ix
        iy += _PAD
        return iy

    def point_blocked(self, x: FloatArray, y: FloatArray) -> BoolArray:
        """True where the point is in an obstacle cell or off the map (half-open cells; docs/guide/maps.md)."""
        x = np.asarray(x, np.float64)
        y = np.asarray(y, np.float64)
        iy, ix = self._cell(np.nan_to_num(x, nan=-1.0), np.nan_to_num(y, nan=-1.0))
        blocked: BoolArray = self._flat[iy * self._wp + ix]
        return blocked | ~np.isfinite(x) | ~np.isfinite(y)

    def window_count(self, x: FloatArray, y: FloatArray) -> NDArray[np.int32]:
        """Obstacle and off-map cells in the safety window centred on each point's cell (summed-area table)."""
        s = self.safety_half
        k = 2 * s + 1
        ix = np.clip(np.floor(np.nan_to_num(x, nan=-1e9)), -k - 1, self.width + k).astype(np.intp)
        iy = np.clip(np.floor(np.nan_to_num(y, nan=-1e9)), -k - 1, self.height + k).astype(np.intp)
        sat = self._sat
        # Window rows iy - s .. iy + s are padded rows iy .. iy + 2s, i.e. SAT rows iy .. iy + k (end exclusive);
        # the part of the window beyond the padded table is off the map and counts as obstacle.
        lo_y = np.clip(iy, 0, sat.shape[0] - 1)
        lo_x = np.clip(ix, 0, sat.shape[1] - 1)
        hi_y = np.clip(iy + k, 0, sat.shape[0] - 1)
        hi_x = np.clip(ix + k, 0, sat.shape[1] - 1)
        inside = sat[hi_y, hi_x] - sat[lo_y, hi_x] - sat[hi_y, lo_x] + sat[lo_y, lo_x]
        area_outside = k * k - (hi_y - lo_y) * (hi_x - lo_x)
        result: NDArray[np.int32] = (inside + area_outside).astype(np.int32)
        return result

    def unsafe(self, x: FloatArray, y: FloatArray) -> BoolArray:
        """True where any obstacle (or off-map) cell lies in the safety window centred on the point's cell.

        O(1) per query: one gather from a table built with the summed-area table. Points off the map are unsafe.
        """
        x = np.asarray(x, np.float64)
        y = np.asarray(y, np.float64)
        i = self._index(np.nan_to_num(x, nan=-1e9), np.nan_to_num(y, nan=-1e9))
        result: BoolArray = self._unsafe_flat[i]
        return result

    def move_checks(
        self, x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray
    ) -> tuple[BoolArray, BoolArray]:
        """``(segment_blocked, unsafe at the end point)`` for N finite moves, sharing the end-point lookup.

        The hot path of the environments.
        """
        i1 = self._index(x1, y1)
        end_blocked = self._flat[i1]
        unsafe: BoolArray = self._unsafe_flat[i1]
        return self._blocked(x0, y0, x1, y1, i1, end_blocked), unsafe

    def clearance(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Distance (px) from each point to the nearest obstacle or off-map square, 0 inside one.

        Exact distance to the obstacle cell nearest to the point's cell centre (a distance transform); this is
        the true clearance or overestimates it by less than one pixel. For metrics, not for collision.
        """
        x = np.asarray(x, np.float64)
        y = np.asarray(y, np.float64)
        iy, ix = self._cell(x, y)
        oy = self._edt_idx[0, iy, ix] - _PAD
        ox = self._edt_idx[1, iy, ix] - _PAD
        dx = np.maximum(np.maximum(ox - x, x - (ox + 1)), 0.0)
        dy = np.maximum(np.maximum(oy - y, y - (oy + 1)), 0.0)
        return np.where(self.point_blocked(x, y), 0.0, np.hypot(dx, dy))

    def path_clearance(self, xy: FloatArray) -> float:
        """The smallest :meth:`clearance` along a polyline ``xy`` (T, 2), sampled every 0.5 px of each segment and at
        every vertex."""
        xy = np.asarray(xy, np.float64)
        pts = [xy[:1]]
        for a, b in zip(xy[:-1], xy[1:]):
            n = max(int(math.ceil(np.hypot(*(b - a)) * 2)), 1)
            t = np.linspace(0, 1, n + 1)[1:, None]
            pts.append(a + (b - a) * t)
        samples = np.concatenate(pts)
        return float(self.clearance(samples[:, 0], samples[:, 1]).min())

    def ray_ranges(
        self, x: FloatArray, y: FloatArray, phi: FloatArray, max_range: float, min_step: float = 2.0, iters: int = 100
    ) -> FloatArray:
        """Range (px) along heading ``phi`` from each point to the first obstacle or off-map square, capped at
        ``max_range``: a range sensor (sonar, lidar, radar) for the observation, not the collision test.

        Sphere tracing: a ray advances by the per-cell lower bound of the obstacle distance while that is at least
        ``min_step``, otherwise by ``min_step`` after the exact segment test has cleared that stretch. A reading
        is therefore never past the first obstacle and at most ``min_step`` short of it (or of ``max_range``); a
        ray still grazing a wall after ``iters`` steps stops there and reads short.
        """
        x, y, phi = np.broadcast_arrays(*(np.asarray(v, np.float64) for v in (x, y, phi)))
        shape = x.shape
        x0, y0 = x.ravel(), y.ravel()
        c, s = np.cos(phi).ravel(), np.sin(phi).ravel()
        t = np.zeros(x0.size)
        lower = self._lower_bound.ravel()
        active = np.flatnonzero(~self.point_blocked(x0, y0))
        for _ in range(iters):
            active = active[t[active] < max_range]
            if active.size == 0:
                break
            ta = t[active]
            px, py = x0[active] + ta * c[active], y0[active] + ta * s[active]
            lb = lower[self._index(px, py)]
            far = lb >= min_step
            t[active[far]] += lb[far]
            near = active[~far]
            if near.size:
                tn = t[near]
                qx, qy = x0[near] + tn * c[near], y0[near] + tn * s[near]
                hit = self.segment_blocked(qx, qy, qx + min_step * c[near], qy + min_step * s[near])
                t[near[~hit]] += min_step
                active = np.concatenate([active[far], near[~hit]])
        result: FloatArray = np.minimum(t, max_range).reshape(shape)
        return result

    def exact_ray_ranges(self, x: FloatArray, y: FloatArray, phi: FloatArray, max_range: float) -> FloatArray:
        """Range (px) along heading ``phi`` from each point to the first obstacle or off-map square it touches,
        capped at ``max_range``: exact under the collision semantics (``usvnav.maps.raycast``), one compiled pass
        over all rays. The formation's sensor keeps :meth:`ray_ranges`."""
        from usvnav.maps.raycast import cast_rays, cast_rays_serial

        x, y, phi = np.broadcast_arrays(*(np.asarray(v, np.float64) for v in (x, y, phi)))
        out = np.empty(x.size)
        cast = cast_rays if x.size >= _PARALLEL_RAYS else cast_rays_serial
        cast(self._ray_table(), _PAD, x.ravel(), y.ravel(), phi.ravel(), float(max_range), EPS, out)
        return out.reshape(x.shape)

    def exact_ray_fans(
        self, x: FloatArray, y: FloatArray, phi: FloatArray, angles: FloatArray, max_range: float
    ) -> FloatArray:
        """(N, K) :meth:`exact_ray_ranges` of N vessels at ``(x, y)`` heading ``phi``, one ray at each bearing
        ``angles`` (K, rad) relative to the heading: the range-sensor fan of every vessel in one call (the fan of
        :meth:`sense`, without a shield)."""
        x = np.ascontiguousarray(x, np.float64).ravel()
        return self.sense(x, y, phi, np.zeros(x.size), angles, max_range, np.empty(0), 0)[0]

    def sense(
        self,
        x: FloatArray,
        y: FloatArray,
        phi: FloatArray,
        speed: FloatArray,
        angles: FloatArray,
        sensor_range: float,
        turns: FloatArray,
        depth: int,
    ) -> tuple[FloatArray, BoolArray, FloatArray]:
        """A range-sensor fan and a safety shield's lookahead for N vessels at ``(x, y)`` heading ``phi``, in one
        compiled pass: ``(rays, keep, reach)``.

        - ``rays`` (N, J): :meth:`exact_ray_fans` at the bearings ``angles`` (J, rad), capped at ``sensor_range``;
        - ``keep`` (N, K): for each heading change of ``turns`` (K, rad), whether turning by it and moving
          ``speed`` px starts a sequence of ``depth`` moves that all stay clear (each a heading change in
          ``turns``, then straight); all False for ``depth`` 0;
        - ``reach`` (N, K): the range along each new heading, capped at ``max(depth, 1) * speed + 1``: the move
          is clear iff it exceeds ``speed``.

        Exact by the ray ranges: a move of length ``v`` is clear iff the range along it exceeds ``v`` (the
        segment test's semantics); a turn whose range exceeds ``depth * v`` keeps clear by sailing straight on,
        one whose range lies between ``v`` and ``depth * v`` is settled ``depth - 1`` moves deep from the pose it
        reaches (depth first, early exit; its turns tried best first by the range sensed nearest their heading,
        deeper ones straight on first). A turn of the same bearing as a sensor ray reads its range off the fan."""
        from usvnav.maps.raycast import sense_fans

        x, y, phi, speed = (np.ascontiguousarray(v, np.float64).ravel() for v in (x, y, phi, speed))
        angles, turns = np.asarray(angles, np.float64), np.asarray(turns, np.float64)
        ray_of_turn, straight_first, nearest = _fan_plan(angles.tobytes(), turns.tobytes())
        rays = np.empty((x.size, angles.size))
        keep = np.zeros((x.size, turns.size), np.bool_)
        reach = np.zeros((x.size, turns.size))
        sense_fans(
            self._ray_table(), _PAD, x, y, phi, speed, angles, float(sensor_range), turns, ray_of_turn, straight_first,
            nearest, int(depth), EPS, rays, keep, reach,
        )  # fmt: skip
        return rays, keep, reach

    def _ray_table(self) -> NDArray[np.uint8]:
        """The padded grid for rays in one byte per cell: ``raycast.LAND`` on obstacles, elsewhere the lower bound
        of the obstacle distance rounded down to whole px (still a lower bound, capped at 254). Built on first use."""
        from usvnav.maps.raycast import LAND

        table = _RAY_TABLES.get(self)
        if table is None:
            table = np.floor(np.clip(self._lower_bound, 0.0, LAND - 1)).astype(np.uint8)
            table[self._flat[: self._wp * self._hp].reshape(self._hp, self._wp)] = LAND
            _RAY_TABLES[self] = table
        return table

    # ---------------------------------------------------------------- segments
    def segment_blocked(
        self, x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray, prefilter: bool = True
    ) -> BoolArray:
        """True where the closed segment (x0, y0)-(x1, y1) touches an obstacle or off-map square.

        Batched over N segments of any length. ``prefilter=False`` runs the exact traversal on every segment
        (the pre-filter never changes the answer; the switch exists for tests and benchmarks).
        """
        x0, y0, x1, y1 = (np.asarray(a, np.float64).ravel() for a in (x0, y0, x1, y1))
        out = np.zeros(x0.shape, np.bool_)
        finite = np.isfinite(x0) & np.isfinite(y0) & np.isfinite(x1) & np.isfinite(y1)
        out[~finite] = True
        todo = np.flatnonzero(finite)
        if todo.size == 0:
            return out
        a, b, c, d = x0[todo], y0[todo], x1[todo], y1[todo]
        if prefilter:
            i1 = self._index(c, d)
            out[todo] = self._blocked(a, b, c, d, i1, self._flat[i1])
        else:
            out[todo] = self._traverse(a, b, c, d)
        return out

    def _blocked(
        self, x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray, i1: NDArray[np.intp], end: BoolArray
    ) -> BoolArray:
        """Exact answer, cheapest test first: end point in an obstacle; two obstacle-free disks around the end
        points covering the segment; a chain of such disks; the full traversal for what is left."""
        lb = self._lower_bound.ravel()
        lb0 = lb[self._index(x0, y0)]
        lb1 = lb[i1]
        length = np.hypot(x1 - x0, y1 - y0)
        free = (lb0 > 0) & (lb1 > 0) & (lb0 + lb1 > length)
        out = end.copy()
        todo = np.flatnonzero(~free & ~end)
        if todo.size:
            a, b, c, d = x0[todo], y0[todo], x1[todo], y1[todo]
            chain_free = self._provably_free(a, b, c, d)
            rest = np.flatnonzero(~chain_free)
            if rest.size:
                out[todo[rest]] = self._traverse(a[rest], b[rest], c[rest], d[rest])
        return out

    def _provably_free(self, x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray) -> BoolArray:
        """True where a chain of obstacle-free disks around sample points covers the whole segment."""
        k = _PREFILTER_SAMPLES
        t = np.linspace(0.0, 1.0, k)
        xs = x0[:, None] + (x1 - x0)[:, None] * t
        ys = y0[:, None] + (y1 - y0)[:, None] * t
        iy, ix = self._cell(xs, ys)
        lb = self._lower_bound[iy, ix]
        spacing = np.hypot(x1 - x0, y1 - y0) / (k - 1)
        covered = (lb[:, :-1] + lb[:, 1:] > spacing[:, None]) & (lb[:, :-1] > 0) & (lb[:, 1:] > 0)
        result: BoolArray = np.asarray(covered.all(axis=1))
        return result

    def _traverse(self, x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray) -> BoolArray:
        """Exact closed supercover test (see the module docstring)."""
        dx = x1 - x0
        dy = y1 - y0
        xmajor = np.abs(dx) >= np.abs(dy)
        # Major coordinate u, minor coordinate w; the segment runs from u0 to u1 with u0 <= u1.
        ua = np.where(xmajor, x0, y0)
        wa = np.where(xmajor, y0, x0)
        ub = np.where(xmajor, x1, y1)
        wb = np.where(xmajor, y1, x1)
        swap = ua > ub
        u0 = np.where(swap, ub, ua)
        u1 = np.where(swap, ua, ub)
        w0 = np.where(swap, wb, wa)
        w1 = np.where(swap, wa, wb)
        du = u1 - u0
        slope = np.divide(w1 - w0, du, out=np.zeros_like(du), where=du > 0)
        # Columns c whose closed slab [c, c+1] meets [u0, u1].
        c_first = np.ceil(u0 - EPS) - 1.0
        c_last = np.floor(u1 + EPS)
        n_cols = int(np.max(c_last - c_first)) + 1
        cols = c_first[:, None] + np.arange(n_cols, dtype=np.float64)
        valid = cols <= c_last[:, None]
        ua_c = np.maximum(cols, u0[:, None])
        ub_c = np.minimum(cols + 1.0, u1[:, None])
        wa_c = w0[:, None] + (ua_c - u0[:, None]) * slope[:, None]
        wb_c = w0[:, None] + (ub_c - u0[:, None]) * slope[:, None]
        lo = np.minimum(wa_c, wb_c)
        hi = np.maximum(wa_c, wb_c)
        r_first = np.ceil(lo - EPS) - 1.0
        r_last = np.floor(hi + EPS)
        rows = r_first[:, :, None] + np.arange(3, dtype=np.float64)
        valid3 = valid[:, :, None] & (rows <= r_last[:, :, None])
        # Flat lookup: x-major reads the padded grid P[w, u], y-major reads its transpose P.T[w, u].
        u_ext = np.where(xmajor, self.width, self.height)[:, None, None]
        w_ext = np.where(xmajor, self.height, self.width)[:, None, None]
        ui = np.clip(cols[:, :, None], -_PAD, u_ext + _PAD - 1).astype(np.intp) + _PAD
        wi = np.clip(rows, -_PAD, w_ext + _PAD - 1).astype(np.intp) + _PAD
        stride = np.where(xmajor, self._wp, self._hp)[:, None, None]
        base = np.where(xmajor, 0, self._wp * self._hp)[:, None, None]
        hits = self._flat[base + wi * stride + ui] & valid3
        result: BoolArray = hits.any(axis=(1, 2))
        return result


def segment_hits_box(
    x0: FloatArray,
    y0: FloatArray,
    x1: FloatArray,
    y1: FloatArray,
    cx: float | FloatArray,
    cy: float | FloatArray,
    half: float | FloatArray,
) -> BoolArray:
    """True where the segment meets the closed axis-aligned square of half-size ``half`` centred at (cx, cy)
    (one square for all segments, or one per segment).

    Slab (Liang-Barsky) clipping, batched.
    """
    x0, y0, x1, y1 = (np.asarray(a, np.float64) for a in (x0, y0, x1, y1))
    t_lo = np.zeros(np.broadcast(x0, y0, x1, y1).shape)
    t_hi = np.ones_like(t_lo)
    for p0, p1, c in ((x0, x1, cx), (y0, y1, cy)):
        d = p1 - p0
        lo_b, hi_b = c - half, c + half
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (lo_b - p0) / d
            tb = (hi_b - p0) / d
        parallel = d == 0
        inside = (p0 >= lo_b) & (p0 <= hi_b)
        t_enter = np.where(parallel, np.where(inside, 0.0, np.inf), np.minimum(ta, tb))
        t_exit = np.where(parallel, np.where(inside, 1.0, -np.inf), np.maximum(ta, tb))
        t_lo = np.maximum(t_lo, t_enter)
        t_hi = np.minimum(t_hi, t_exit)
    result: BoolArray = t_lo <= t_hi
    return result


def in_box(x: FloatArray, y: FloatArray, cx: float, cy: float, half: float) -> BoolArray:
    """True where the point lies in the closed square of half-size ``half`` centred at (cx, cy)."""
    result: BoolArray = (np.abs(np.asarray(x) - cx) <= half) & (np.abs(np.asarray(y) - cy) <= half)
    return result


def start_pool(
    occ: BoolArray, start: tuple[float, float], goal: tuple[float, float], max_margin: int
) -> tuple[BoolArray, int]:
    """Cells for exploring starts: ``max_margin`` px clear of land and connected to the goal through water.

    Connected means in the goal's component among the cells ``m`` px clear of land, for the largest ``m <=
    max_margin`` that also holds the scenario start: a harbour entrance narrower than ``2 * max_margin`` would
    otherwise cut the start's side off (an earlier version sampled only inside Portsmouth Harbour). Cells of a
    passage narrower than ``2 * max_margin`` are left out of the pool unless nothing else is left. Returns
    ``(mask, m)``."""
    (sx, sy), (gx, gy) = start, goal
    clear = reachable_mask(occ, max_margin)[1]
    for m in range(max_margin, -1, -1):
        labels, _ = reachable_mask(occ, m)
        label = labels[int(gy), int(gx)]
        if label and labels[int(sy), int(sx)] == label:
            component = labels == label
            pool = component & clear
            return (pool if pool.any() else component), m
    raise MapError(f"start ({sx:g}, {sy:g}) and goal ({gx:g}, {gy:g}) are not connected through water")


def reachable_mask(occ: BoolArray, margin: int = 0) -> tuple[NDArray[np.int32], BoolArray]:
    """Connected components (4-connected) of the water cells that keep ``margin`` cells from land and the edge.

    Returns ``(labels, navigable)``: ``labels[iy, ix]`` is the component id (0 = not navigable).
    """
    navigable = ~occ
    if margin > 0:
        size = 2 * margin + 1
        blocked = ndimage.maximum_filter(occ.astype(np.uint8), size=size, mode="constant", cval=1) > 0
        navigable = ~blocked
    labels, _ = ndimage.label(navigable)
    return labels.astype(np.int32), navigable
