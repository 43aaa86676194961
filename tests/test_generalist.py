"""The generalist's world: exact range rays, generated maps, mission pools, the multi-map core."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvnav.envs.generalist import GeneralistConfig, GeneralistCore
from usvnav.envs.single import SINGLE_ACTIONS_RAD
from usvnav.maps import named_map
from usvnav.maps.geometry import CollisionRaster, reachable_mask
from usvnav.maps.grid import OccupancyGrid
from usvnav.maps.missions import build_pool, tile_maps
from usvnav.maps.procedural import FAMILIES, MARGIN_PX, generated_map
from usvnav.sea.kinematics import advance


def bisected_ranges(raster, x, y, phi, max_range, iters=60):
    """Brute force: the largest t for which the exact segment test says the move (x, y) -> + t (cos, sin) is free."""
    c, s = np.cos(phi), np.sin(phi)
    free_all = ~raster.segment_blocked(x, y, x + max_range * c, y + max_range * s)
    lo, hi = np.zeros(x.size), np.full(x.size, max_range)
    for _ in range(iters):
        mid = (lo + hi) / 2
        hit = raster.segment_blocked(x, y, x + mid * c, y + mid * s)
        hi, lo = np.where(hit, mid, hi), np.where(hit, lo, mid)
    out = np.where(free_all, max_range, hi)
    out[raster.point_blocked(x, y)] = 0.0
    return out


def water_points(grid, n, rng, near_land=False):
    occ = grid.occ
    if near_land:  # water cells next to land: where rays graze corners and edges
        from scipy import ndimage

        occ = ~(ndimage.binary_dilation(grid.occ) & ~grid.occ)
    cells = np.argwhere(~occ)
    pick = cells[rng.integers(0, len(cells), n)]
    return pick[:, 1] + rng.random(n), pick[:, 0] + rng.random(n)


@pytest.mark.parametrize("name", ["dense", "complex"])
@pytest.mark.parametrize("near_land", [False, True])
def test_exact_rays_match_bisection_on_the_segment_test(name, near_land):
    grid = named_map(name)
    raster = CollisionRaster.build(grid, 0)
    rng = np.random.default_rng(7)
    x, y = water_points(grid, 1500, rng, near_land)
    phi = rng.uniform(-math.pi, math.pi, x.size)
    got = raster.exact_ray_ranges(x, y, phi, 150.0)
    ref = bisected_ranges(raster, x, y, phi, 150.0)
    np.testing.assert_allclose(got, ref, atol=1e-6)
    # the sphere tracer of the formation's sensor is never past the exact reading and at most 2 px short
    old = raster.ray_ranges(x, y, phi, 150.0)
    assert np.all(old <= got + 1e-9) and np.all(got - old <= 2.0 + 1e-9)


def test_axis_aligned_and_diagonal_rays_by_hand():
    occ = np.zeros((20, 20), bool)
    occ[10, 15] = True  # one obstacle square [15, 16] x [10, 11]
    raster = CollisionRaster.build(OccupancyGrid(occ, "one"), 0)
    x = np.array([5.5, 5.5, 5.5, 14.0, 5.0])
    y = np.array([10.5, 11.0, 12.0, 9.0, 5.0])
    phi = np.array([0.0, 0.0, 0.0, math.pi / 4, math.pi / 4])
    got = raster.exact_ray_ranges(x, y, phi, 30.0)
    # through the middle of the square's row: its west edge at x = 15 (9.5 px); along its top edge (y = 11,
    # the edge counts as touching): 9.5 px; one row up: misses, runs to the east map edge at x = 20 (14.5 px);
    # diagonal from (14, 9) touches the square's corner (15, 10) at sqrt 2; from (5, 5) along the diagonal:
    # reaches the corner (20, 20) of the map after 15 sqrt 2
    np.testing.assert_allclose(got, [9.5, 9.5, 14.5, math.sqrt(2), 15 * math.sqrt(2)], atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(10.0, 300.0), st.integers(1, 30))
def test_ray_fans_are_the_rays(seed, max_range, n_angles):
    """Fans of any size (four lanes march the rays, each taking the next ray of the fan when its own ends, so
    also fans of fewer rays than lanes) read the ranges of the single rays; from land or off the map every ray
    reads 0."""
    grid = generated_map(seed, size=128)
    raster = CollisionRaster.build(grid, 0)
    rng = np.random.default_rng(seed)
    x, y = water_points(grid, 40, rng)
    phi = rng.uniform(-math.pi, math.pi, 40)
    angles = np.linspace(0, 2 * math.pi, n_angles, endpoint=False)
    fan = raster.exact_ray_fans(x, y, phi, angles, max_range)
    assert fan.shape == (40, n_angles) and np.all((fan >= 0) & (fan <= max_range))
    ref = bisected_ranges(
        raster, np.repeat(x, n_angles), np.repeat(y, n_angles), (phi[:, None] + angles).ravel(), max_range
    )
    np.testing.assert_allclose(fan.ravel(), ref, atol=1e-6)
    land = [[ix + 0.5, iy + 0.5] for iy, ix in np.argwhere(grid.occ)[:1]]  # open-water maps have none
    off = np.array([*land, [-5.0, 3.0], [3.0, grid.height + 9.0], [np.nan, 1.0]])
    assert not raster.exact_ray_fans(off[:, 0], off[:, 1], np.zeros(len(off)), angles, max_range).any()


@pytest.mark.parametrize("family", FAMILIES)
def test_generated_maps_are_reproducible_and_connected(family):
    for seed in range(8):
        a, b = generated_map(seed, family, 128), generated_map(seed, family, 128)
        np.testing.assert_array_equal(a.occ, b.occ)
        labels, navigable = reachable_mask(a.occ, MARGIN_PX)
        assert navigable.any() and labels.max() == 1, (family, seed)  # one basin of navigable water
        assert (~a.occ).mean() >= 0.3
    assert not np.array_equal(generated_map(0, family, 128).occ, generated_map(1, family, 128).occ)


def test_a_seed_draws_the_families_it_drew_before_the_ria():
    """Maps asked for by seed alone come from the first five families, as before the ria family existed (every
    trained generalist's maps and the bench's depend on it). A ria's goals mostly lie out of sight behind land
    (in a creek, up another arm of the estuary), as on the real harbours, and more often than on open water."""
    from usvnav.maps.procedural import SEEDED_FAMILIES

    assert "ria" not in SEEDED_FAMILIES and set(SEEDED_FAMILIES) | {"ria"} == set(FAMILIES)
    drawn = {generated_map(seed, size=64).name.split("-")[1] for seed in range(60)}
    assert drawn == set(SEEDED_FAMILIES)

    def out_of_sight(family: str) -> float:
        hidden = []
        for seed in range(4):
            grid = generated_map(seed, family)
            pool = build_pool([grid], 4, np.random.default_rng(seed), 10.0, 40.0, 400.0)
            entry, xy = pool.sample(np.random.default_rng(seed), 200)
            goal = pool.goals[entry]
            hidden.append(CollisionRaster.build(grid, 0).segment_blocked(xy[:, 0], xy[:, 1], goal[:, 0], goal[:, 1]))
        return float(np.concatenate(hidden).mean())

    assert out_of_sight("ria") > 0.35 > 0.15 > out_of_sight("open")


def test_ria_maps_join_the_training_maps():
    cfg = GeneralistConfig(train_maps=2, ria_maps=2, map_size=128, goals_per_map=1, map_seed=5, mission_px=(10.0, 90.0))
    names = [m.name for m in GeneralistCore.from_config(cfg, None, 2).maps]
    assert names[2:] == ["gen-ria-5", "gen-ria-6"] and not any("ria" in n for n in names[:2])
    with pytest.raises(ValueError, match="ria_maps"):
        GeneralistConfig(ria_maps=-1)


def test_mission_pools_are_connected_and_reproducible():
    maps = [generated_map(s, size=128) for s in range(4)]
    a = build_pool(maps, 3, np.random.default_rng(5), min_px=30.0, max_px=200.0)
    b = build_pool(maps, 3, np.random.default_rng(5), min_px=30.0, max_px=200.0)
    for name in ("map_index", "goals", "fields", "starts", "offsets"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    entry, xy = a.sample(np.random.default_rng(1), 500)
    g = a.geodesic(entry, xy[:, 0], xy[:, 1])
    assert np.all(np.isfinite(g)) and np.all((g >= 30.0) & (g <= 200.0))
    for e, (x, y) in zip(entry[:50], xy[:50]):  # start on water, clear of land, goal on water
        grid = maps[a.map_index[e]]
        assert not grid.occ[int(y), int(x)]
        gx, gy = a.goals[e]
        assert not grid.occ[int(gy), int(gx)]


def test_atlas_keeps_maps_apart_and_every_ray_in_its_map():
    maps = [generated_map(s, "open", 64) for s in range(5)]
    atlas = tile_maps(maps, gap=4)
    for m, g in enumerate(maps):
        ox, oy = atlas.origins[m].astype(int)
        np.testing.assert_array_equal(atlas.grid.occ[oy : oy + 64, ox : ox + 64], g.occ)
    raster = CollisionRaster.build(atlas.grid, 0)
    # a ray east from the middle of an empty map stops at its own edge, not in the next map
    ox, oy = atlas.origins[1]
    r = raster.exact_ray_ranges(np.array([ox + 32.0]), np.array([oy + 32.0]), np.array([0.0]), 500.0)
    single = CollisionRaster.build(maps[1], 0).exact_ray_ranges(
        np.array([32.0]), np.array([32.0]), np.array([0.0]), 500
    )
    np.testing.assert_allclose(r, single)


def small_core(n=64, **cfg):
    maps = [generated_map(s, size=128) for s in range(6)]
    config = GeneralistConfig(goals_per_map=2, mission_px=(30.0, 200.0), **cfg)
    return GeneralistCore(maps, n, config)


def test_core_steps_all_maps_at_once_and_reseeds_identically():
    core = small_core(chart=True)
    obs = core.reset(seed=3)
    assert obs.shape == (64, 24 + 5 + 3) and np.isfinite(obs).all()
    lo, hi = core.observation_bounds()
    rng = np.random.default_rng(0)
    acts = rng.integers(0, 13, (60, 64))
    trace = []
    for a in acts:
        out = core.step(a)
        assert np.all(out.obs >= lo - 1e-6) and np.all(out.obs <= hi + 1e-6)
        trace.append(out.reward.copy())
    assert len(set(core.pool.map_index[core.entry])) > 1  # vessels on several maps in one step
    again = small_core(chart=True)
    again.reset(seed=3)
    for a, r in zip(acts, trace):
        np.testing.assert_array_equal(again.step(a).reward, r)


def test_rewards_by_hand_in_open_water():
    occ = np.zeros((100, 100), bool)
    grid = OccupancyGrid(occ, "water")
    cfg = GeneralistConfig(speed=(10.0, 10.0), goals_per_map=1, mission_px=(20.0, 60.0), goal_half=5.0)
    core = GeneralistCore([grid], 1, cfg, autoreset=False)
    core.reset(seed=0)
    gx, gy = core.pool.goals[core.entry[0]]
    # put the vessel 30.5 px from the goal area's edge on the side towards the map centre, heading at it
    side = -1.0 if gx > 50 else 1.0
    core.x[:], core.y[:], core.phi[:] = gx + side * (5.0 + 30.5), gy, (0.0 if side < 0 else math.pi)
    core.to_go[:] = core.pool.geodesic(core.entry, core.x, core.y)
    out = core.step(np.array([6]))
    t = {k: float(v[0]) for k, v in out.terms.items()}
    # the fast-marching field is the straight-line distance in open water (to within the march's error)
    assert t["progress"] == pytest.approx(1.0, abs=0.05) and t["step_cost"] == -0.05 and t["terminal"] == 0.0
    for _ in range(2):
        out = core.step(np.array([6]))
    assert not out.success[0]
    out = core.step(np.array([6]))  # 40 px travelled: inside the goal area
    assert out.success[0] and out.terms["terminal"][0] == 10.0 and out.terminated[0]


def test_observation_is_invariant_to_rotating_the_whole_scene():
    base = generated_map(11, "blobs", 128)
    # np.rot90 on occ[iy, ix] (row 0 south) turns the world 90 deg clockwise: (x, y) -> (y, H - x)
    rot = OccupancyGrid(np.rot90(base.occ).copy(), "rotated")
    cfg = GeneralistConfig(goals_per_map=1, mission_px=(30.0, 150.0), speed=(20.0, 20.0), chart=False)
    a = GeneralistCore([base], 1, cfg, autoreset=False)
    b = GeneralistCore([rot], 1, cfg, autoreset=False)
    a.reset(seed=0)
    b.reset(seed=0)
    h = base.occ.shape[0]
    gx, gy = a.pool.goals[0]
    b.pool.goals[0] = (gy, h - gx)
    b.entry[:], a.entry[:] = 0, 0
    a.x[:], a.y[:], a.phi[:] = 40.3, 60.7, 0.4
    b.x[:], b.y[:], b.phi[:] = 60.7, h - 40.3, 0.4 - math.pi / 2
    np.testing.assert_allclose(a.observe(), b.observe(), atol=1e-5)


def brute_keeps(raster, x, y, phi, v, depth):
    """(M, 13) brute force over all 13**depth move sequences with the exact segment test: which first turns
    start ``depth`` clear moves."""
    turns = np.deg2rad(np.arange(-60, 61, 10.0))
    if depth == 0:
        return np.ones((x.size, 13), bool)
    out = np.zeros((x.size, 13), bool)
    for k, t in enumerate(turns):
        h = phi + t
        x1, y1 = x + v * np.cos(h), y + v * np.sin(h)
        clear = ~raster.segment_blocked(x, y, x1, y1)
        out[:, k] = clear
        if depth > 1 and clear.any():
            rows = np.flatnonzero(clear)
            out[rows, k] = brute_keeps(raster, x1[rows], y1[rows], h[rows], v[rows], depth - 1).any(axis=1)
    return out


@pytest.mark.parametrize("depth", [1, 2, 3])
def test_shield_allows_exactly_the_move_sequences_the_segment_test_clears(depth):
    core = small_core(n=160, shield=depth, clearance=0)
    core.reset(seed=4)
    rng = np.random.default_rng(2)
    checked = stuck = narrowed = 0
    for _ in range(12 if depth < 3 else 6):
        mask = core.mask.copy()
        ax, ay = core._atlas_xy(core.x, core.y, core.entry)
        want = brute_keeps(core.raster, ax, ay, core.phi, core.speed, depth)
        ok = want.any(axis=1)
        np.testing.assert_array_equal(mask[ok], want[ok])  # exact wherever some sequence keeps clear
        assert mask.any(axis=1).all()  # never an empty mask
        one = brute_keeps(core.raster, ax, ay, core.phi, core.speed, 1)
        fallback = ~ok & one.any(axis=1)  # no depth-step sequence, some clear move: a shorter lookahead's moves
        assert (mask[fallback] <= one[fallback]).all() and mask[fallback].any(axis=1).all()
        checked, stuck = checked + int(ok.sum()), stuck + int((~ok).sum())
        narrowed += int((one[ok] & ~want[ok]).sum())
        out = core.step(np.array([rng.choice(np.flatnonzero(m)) for m in mask]))
        assert not out.collision[one.any(axis=1)].any()  # an allowed move never collides where one is clear
    assert checked > 500
    if depth > 1:
        assert narrowed > 0  # the lookahead does forbid clear moves that lead into a pocket


def test_shield_keeps_its_clearance_where_it_can():
    """With ``clearance=2`` the allowed moves are those that keep 2 px from land (exact, against land grown by
    2 cells: brute force), wherever a vessel has one; elsewhere the plain shield's."""
    from scipy import ndimage

    core = small_core(n=200, clearance=2)
    core.reset(seed=6)
    grown = ndimage.binary_dilation(core.atlas.grid.occ, structure=np.ones((5, 5), bool), border_value=1)
    grown_raster = CollisionRaster.build(OccupancyGrid(grown, "grown"), 0)
    rng = np.random.default_rng(3)
    kept = fell_back = 0
    for _ in range(10):
        mask = core.mask.copy()
        ax, ay = core._atlas_xy(core.x, core.y, core.entry)
        margin = brute_keeps(grown_raster, ax, ay, core.phi, core.speed, 2)
        plain = brute_keeps(core.raster, ax, ay, core.phi, core.speed, 2)
        has = margin.any(axis=1)
        np.testing.assert_array_equal(mask[has], margin[has])
        fallback = ~has & plain.any(axis=1)
        np.testing.assert_array_equal(mask[fallback], plain[fallback])
        for i in np.flatnonzero(has):  # every allowed move stays >= 2 px from land (sampled every 0.1 px)
            for k in np.flatnonzero(mask[i]):
                h = core.phi[i] + SINGLE_ACTIONS_RAD[k]
                t = np.linspace(0, core.speed[i], 200)
                d = core.raster.clearance(ax[i] + t * np.cos(h), ay[i] + t * np.sin(h))
                assert d.min() >= 2.0 - 1e-9
        kept, fell_back = kept + int(has.sum()), fell_back + int(fallback.sum())
        core.step(np.array([rng.choice(np.flatnonzero(m)) for m in mask]))
    assert kept > 1000 and fell_back > 0


def test_configs_written_before_the_lookahead_read_as_they_were_trained():
    from usvnav.training.config import TrainConfig, resolve_config

    d = resolve_config("generalist").to_json()
    d["env"]["shield"] = True
    del d["env"]["sensor_fan"], d["env"]["clearance"], d["env"]["ria_maps"]
    env = TrainConfig.from_json(d).env
    assert (env.shield, env.sensor_fan, env.clearance, env.ria_maps) == (1, "uniform", 0, 0)
    with pytest.raises(ValueError, match="shield must be a lookahead"):
        GeneralistConfig(shield=True)
    with pytest.raises(ValueError, match="clearance is kept by the shield"):
        GeneralistConfig(shield=0, clearance=2)


def test_sensor_fan_puts_rays_on_the_moves_and_reads_the_shield_off_them():
    from usvnav.envs.generalist import sensor_bearings

    deg = np.rad2deg(sensor_bearings(24, "actions"))
    expected = [*range(0, 61, 10), *range(80, 181, 20), *range(-160, -79, 20), *range(-60, 0, 10)]
    np.testing.assert_allclose(deg, expected, atol=1e-12)  # counter-clockwise from dead ahead
    assert set(SINGLE_ACTIONS_RAD) <= set(sensor_bearings(24, "actions"))  # bit-equal bearings
    np.testing.assert_allclose(np.rad2deg(sensor_bearings(8, "uniform")), [0, 45, 90, 135, 180, -135, -90, -45])
    with pytest.raises(ValueError, match="needs n_rays >= 13"):
        GeneralistConfig(n_rays=12)
    core = small_core(n=300)
    core.reset(seed=1)
    ax, ay = core._atlas_xy(core.x, core.y, core.entry)
    r = core.config.sensor_range
    fused_rays, keep, reach = core.raster.sense(ax, ay, core.phi, core.speed, core._angles, r, SINGLE_ACTIONS_RAD, 2)
    np.testing.assert_array_equal(fused_rays, core.raster.exact_ray_fans(ax, ay, core.phi, core._angles, r))
    _, keep_alone, reach_alone = core.raster.sense(ax, ay, core.phi, core.speed, np.empty(0), 0, SINGLE_ACTIONS_RAD, 2)
    np.testing.assert_array_equal(reach, reach_alone)  # read off the fan = cast on its own, bit for bit
    np.testing.assert_array_equal(keep, keep_alone)


def test_cached_collision_is_the_segment_test():
    """The step answers collisions from the rays of the last sensing where the pose is unchanged: the same
    verdicts as the exact segment test, also after the state is changed behind the core's back."""
    core = small_core(n=256, shield=0, clearance=0)
    core.reset(seed=3)
    rng = np.random.default_rng(5)
    hits = 0
    for step in range(30):
        if step % 7 == 3:
            core.phi = core.phi + 0.3  # stale rows: the segment test answers
        a = rng.integers(0, 13, core.num_envs)
        x1, y1, _ = advance(core.x, core.y, core.phi, SINGLE_ACTIONS_RAD[a], core.speed)
        ax0, ay0 = core._atlas_xy(core.x, core.y, core.entry)
        ax1, ay1 = core._atlas_xy(x1, y1, core.entry)
        truth = core.raster.segment_blocked(ax0, ay0, ax1, ay1)
        out = core.step(a)
        np.testing.assert_array_equal(out.collision, truth)
        hits += int(truth.sum())
    assert hits > 100
