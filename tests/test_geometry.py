"""Exact raster geometry against brute force (rational arithmetic and dense sampling)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reference import blocked_exact, blocked_sampled, segment_touches_square
from usvnav.maps import CollisionRaster, MapError, OccupancyGrid, segment_hits_box
from usvnav.maps.geometry import reachable_mask

# Coordinates on a 1/16 px lattice: exact in binary floating point, and any genuine near miss of a grid corner
# is then far larger than the 1e-9 px tolerance, so the exact rational reference is the right oracle.
coord = st.integers(-48, 16 * 26 + 48).map(lambda k: k / 16)


@st.composite
def grid_and_segments(draw):
    h = draw(st.integers(3, 24))
    w = draw(st.integers(3, 24))
    density = draw(st.sampled_from([0.02, 0.1, 0.3]))
    seed = draw(st.integers(0, 2**31))
    occ = np.random.default_rng(seed).random((h, w)) < density
    occ[0, 0] = False
    segs = draw(st.lists(st.tuples(coord, coord, coord, coord), min_size=1, max_size=25))
    return occ, np.array(segs, dtype=np.float64)


@settings(max_examples=150, deadline=None)
@given(grid_and_segments(), st.booleans())
def test_segment_test_equals_exact_reference(case, prefilter):
    occ, segs = case
    raster = CollisionRaster.build(OccupancyGrid(occ))
    got = raster.segment_blocked(*segs.T, prefilter=prefilter)
    want = [blocked_exact(occ, *s) for s in segs]
    assert got.tolist() == want


@settings(max_examples=80, deadline=None)
@given(grid_and_segments())
def test_dense_sampling_never_finds_a_missed_collision(case):
    occ, segs = case
    raster = CollisionRaster.build(OccupancyGrid(occ))
    got = raster.segment_blocked(*segs.T)
    for s, g in zip(segs, got):
        if blocked_sampled(occ, *s):
            assert g, f"segment {s} crosses an obstacle sample but was reported free"


@pytest.mark.parametrize("angle_deg", [0, 1, 17, 45, 63, 89.5, 90, 135, 180, 225, 270, 300, 359])
def test_one_pixel_wall_is_never_tunnelled_at_50px(angle_deg):
    # A vertical and a horizontal 1-px wall through the middle of a 200 x 200 map; every 50 px step that
    # straddles a wall must collide, whichever angle it crosses at.
    occ = np.zeros((200, 200), bool)
    occ[:, 100] = True
    occ[100, :] = True
    raster = CollisionRaster.build(OccupancyGrid(occ))
    a = math.radians(angle_deg)
    rng = np.random.default_rng(int(angle_deg * 10))
    x0 = rng.uniform(60, 140, 4000)
    y0 = rng.uniform(60, 140, 4000)
    x1 = x0 + 50 * math.cos(a)
    y1 = y0 + 50 * math.sin(a)
    crosses = ((np.minimum(x0, x1) <= 101) & (np.maximum(x0, x1) >= 100)) | (
        (np.minimum(y0, y1) <= 101) & (np.maximum(y0, y1) >= 100)
    )
    got = raster.segment_blocked(x0, y0, x1, y1)
    assert crosses.any()
    np.testing.assert_array_equal(got, crosses)


def test_diagonal_wall_of_corner_touching_cells_blocks_crossings():
    # Cells (i, i) form a diagonal wall that only touches itself at corners; a segment crossing the
    # anti-diagonal between two cells passes exactly through a shared corner and must collide.
    occ = np.zeros((50, 50), bool)
    idx = np.arange(50)
    occ[idx, idx] = True
    raster = CollisionRaster.build(OccupancyGrid(occ))
    # From below-right to above-left through the corner (20, 20) shared by cells (19, 19) and (20, 20).
    assert raster.segment_blocked(np.array([25.0]), np.array([15.0]), np.array([15.0]), np.array([25.0]))[0]
    # A segment parallel to the wall, 2 px off it, is free.
    assert not raster.segment_blocked(np.array([12.5]), np.array([10.5]), np.array([42.5]), np.array([40.5]))[0]


def test_exact_corner_and_edge_touches():
    occ = np.zeros((10, 10), bool)
    occ[5, 5] = True  # the square [5, 6] x [5, 6]
    r = CollisionRaster.build(OccupancyGrid(occ))

    def blocked(*s):
        return bool(r.segment_blocked(*(np.array([v]) for v in s))[0])

    assert blocked(3.0, 3.0, 5.0, 5.0)  # ends exactly on the corner
    assert blocked(4.0, 6.0, 5.0, 7.0) is False
    assert blocked(4.0, 7.0, 7.0, 4.0)  # through the corner (5, 6) and on across the square
    assert blocked(3.0, 8.0, 6.0, 5.0)  # touches only the corner (6, 5)? passes (5, 6): corner touch
    assert blocked(2.0, 6.0, 9.0, 6.0)  # runs along the top edge y = 6
    assert not blocked(2.0, 6.25, 9.0, 6.25)
    assert not blocked(4.5, 4.5, 4.9, 4.9)
    assert blocked(0.0, 5.5, 0.0, 5.5)  # a point on the map's west edge touches the off-map cell


def test_prefilter_never_changes_the_answer_on_a_real_map():
    from usvnav.maps import named_map

    raster = CollisionRaster.build(named_map("dense"))
    rng = np.random.default_rng(0)
    x0, y0 = rng.uniform(-5, 505, (2, 20000))
    a = rng.uniform(-math.pi, math.pi, 20000)
    v = rng.choice([30.0, 50.0], 20000)
    x1, y1 = x0 + v * np.cos(a), y0 + v * np.sin(a)
    np.testing.assert_array_equal(
        raster.segment_blocked(x0, y0, x1, y1, prefilter=True), raster.segment_blocked(x0, y0, x1, y1, prefilter=False)
    )


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31), st.integers(0, 12))
def test_safety_window_matches_brute_force(seed, half):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(5, 40, 2)
    occ = rng.random((h, w)) < 0.03
    occ[0, 0] = False
    raster = CollisionRaster.build(OccupancyGrid(occ), safety_half=half)
    xs = rng.uniform(-3, w + 3, 200)
    ys = rng.uniform(-3, h + 3, 200)
    pad = half + 5
    padded = np.pad(occ, pad, constant_values=True)
    want_count, want_unsafe = [], []
    for x, y in zip(xs, ys):
        ix, iy = int(np.floor(x)) + pad, int(np.floor(y)) + pad
        window = padded[iy - half : iy + half + 1, ix - half : ix + half + 1]
        want_count.append(int(window.sum()))
        off_map = not (0 <= x < w and 0 <= y < h)
        want_unsafe.append(off_map or bool(window.any()))
    assert raster.window_count(xs, ys).tolist() == want_count
    assert raster.unsafe(xs, ys).tolist() == want_unsafe


def test_clearance_is_close_to_brute_force():
    from usvnav.maps import named_map

    grid = named_map("intermediate")
    raster = CollisionRaster.build(grid)
    rng = np.random.default_rng(1)
    xs, ys = rng.uniform(0, 500, (2, 300))
    got = raster.clearance(xs, ys)
    oy, ox = np.nonzero(np.pad(grid.occ, 1, constant_values=True))
    oy, ox = oy - 1, ox - 1
    for x, y, g in zip(xs, ys, got):
        dx = np.maximum(np.maximum(ox - x, x - (ox + 1)), 0)
        dy = np.maximum(np.maximum(oy - y, y - (oy + 1)), 0)
        true = np.hypot(dx, dy).min()
        assert true - 1e-9 <= g <= true + 1.0


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, st.integers(0, 20), st.integers(0, 20), st.integers(1, 6))
def test_goal_box_hit_matches_exact(x0, y0, x1, y1, cx, cy, half):
    got = bool(segment_hits_box(np.array(x0), np.array(y0), np.array(x1), np.array(y1), cx, cy, half))
    # A box of half-size h is the union of (2h)^2 unit squares; test those exactly.
    want = any(
        segment_touches_square(x0, y0, x1, y1, sx, sy)
        for sx in range(cx - half, cx + half)
        for sy in range(cy - half, cy + half)
    )
    assert got == want


def test_reachable_mask_margin():
    occ = np.zeros((30, 30), bool)
    occ[:, 15] = True
    occ[10:12, 15] = False  # a 2-px gap
    labels, nav = reachable_mask(occ, margin=0)
    assert labels[5, 5] == labels[5, 25]
    labels, nav = reachable_mask(occ, margin=3)
    assert labels[15, 5] != labels[15, 25] or not nav[15, 25]


def test_start_pool_crosses_an_entrance_narrower_than_the_margin():
    # Two basins joined by a 12 px gap in a wall at y in [95, 105): at a 10 px margin the gap is closed, so the
    # pool comes from the largest margin that still joins the start's basin (south) to the goal's (north) ...
    from usvnav.maps.geometry import start_pool

    occ = np.zeros((200, 200), bool)
    occ[95:105, :94] = True
    occ[95:105, 106:] = True
    pool, margin = start_pool(occ, start=(100.5, 30.5), goal=(100.5, 170.5), max_margin=10)
    assert margin == 5  # a 12 px gap keeps cells 5 px clear of land on both sides of its centre line
    # ... and keeps only cells 10 px clear of land: both basins are in, the gap itself and the shore are not.
    assert pool[30, 100] and pool[170, 100]
    assert not pool[100, 100] and not pool[88, 50] and not pool[5, 100]
    labels, clear = reachable_mask(occ, 10)
    np.testing.assert_array_equal(pool, clear)
    occ[95:105, 94:106] = True  # closed: no margin joins them
    with pytest.raises(MapError, match="not connected"):
        start_pool(occ, start=(100.5, 30.5), goal=(100.5, 170.5), max_margin=10)


def _first_hit(r, x, y, phi, max_range):
    """Brute force: the shortest t at which the exact (closed-square) segment test blocks [0, t], by bisection."""
    c, s = math.cos(phi), math.sin(phi)

    def blocked(t):
        return bool(r.segment_blocked(np.array([x]), np.array([y]), np.array([x + t * c]), np.array([y + t * s]))[0])

    if not blocked(max_range):
        return max_range
    lo, hi = 0.0, max_range
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if blocked(mid) else (mid, hi)
    return hi


def test_ray_ranges_read_walls_and_open_water():
    occ = np.zeros((200, 200), bool)
    occ[:, 150:] = True  # land from x = 150
    r = CollisionRaster.build(OccupancyGrid(occ, "shore"))
    got = r.ray_ranges(
        np.array([100.3, 100.3, 100.3]), np.array([80.0, 80.0, 80.0]), np.array([0.0, math.pi, 0.3]), 60.0
    )
    assert got[0] == pytest.approx(49.7, abs=2.0)  # straight at the shore 49.7 px away
    assert got[1] == 60.0  # nothing within range astern
    assert got[2] == pytest.approx(49.7 / math.cos(0.3), abs=2.0)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(5, 195),
    st.floats(5, 195),
    st.floats(-math.pi, math.pi),
    st.lists(st.tuples(st.integers(0, 190), st.integers(0, 190), st.integers(2, 30), st.integers(2, 30)), max_size=6),
)
def test_ray_ranges_never_read_far_past_the_first_obstacle(x, y, phi, boxes):
    occ = np.zeros((200, 200), bool)
    for bx, by, bw, bh in boxes:
        occ[by : by + bh, bx : bx + bw] = True
    r = CollisionRaster.build(OccupancyGrid(occ, "boxes"))
    got = float(r.ray_ranges(np.array(x), np.array(y), np.array(phi), 80.0))
    true = _first_hit(r, x, y, phi, 80.0)
    assert 0.0 <= got <= 80.0
    assert true - 2.0 - 1e-6 <= got <= true + 1e-6  # never past the first hit, at most one 2 px step short
