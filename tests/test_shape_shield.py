"""The shield's shape keeping (``shape_shield``) and its margin from land (``shield_margin``), against brute force
and hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from test_formation import GOAL, shield_reference, water
from usvnav.envs.formation import JOINT_TABLE, VESSEL_ACTIONS_DEG, FormationConfig
from usvnav.envs.gym import make_formation_core
from usvnav.maps import OccupancyGrid

SETTINGS = {"speed": 30.0, "shield": 1, "shape_shield": "ranges"}


def summed_range_error(core, x, y):
    """Sum over the three pairs of how far (px) each distance lies outside its range, one pair at a time."""
    lo, hi = core.pair_ranges
    total = 0.0
    for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        d = float(np.hypot(x[i] - x[j], y[i] - y[j]))
        total += lo[k] - d if d < lo[k] else (d - hi[k] if d > hi[k] else 0.0)
    return total


def heading_spread(phi):
    """Largest pairwise heading difference (rad), pair by pair."""
    return max(abs((phi[i] - phi[j] + np.pi) % (2 * np.pi) - np.pi) for i, j in ((0, 1), (0, 2), (1, 2)))


def _shape_reference(core, x, y, phi, k, reform_px, rigid):
    """Brute force of the shape shield: the collision shield's joint actions; unless the leader is in the narrows
    (exact rays abeam, port + starboard < D3 max), those whose summed range error after the step is at most
    max(least allowed, now - reform_px); with ``rigid``, in shape, of those the ones whose heading spread does
    not grow, if any."""
    allowed = shield_reference(core, x, y, phi, k)
    cap = 2 * 65.0
    abeam = [core.raster.exact_ray_ranges(x[:1], y[:1], phi[:1] + side, cap)[0] for side in (np.pi / 2, -np.pi / 2)]
    if sum(abeam) < 65.0:
        return allowed
    speed = core.config.speed
    after, spread = np.empty(27), np.empty(27)
    for j, turns in enumerate(JOINT_TABLE):
        ph = phi + np.deg2rad(VESSEL_ACTIONS_DEG[turns])
        after[j] = summed_range_error(core, x + speed * np.cos(ph), y + speed * np.sin(ph))
        spread[j] = heading_spread(ph)
    now = summed_range_error(core, x, y)
    kept = allowed & (after <= max(after[allowed].min(), now - reform_px) + 1e-9)
    if rigid and now == 0:
        steady = kept & (spread <= heading_spread(phi) + 1e-9)
        kept = steady if steady.any() else kept
    return kept


@pytest.mark.parametrize(("k", "mode"), [(1, "ranges"), (3, "ranges"), (2, "rigid")])
def test_shape_shield_matches_brute_force(k, mode):
    core = make_formation_core(32, map="dense", speed=30.0, random_start=True)
    core.rng = np.random.default_rng(k)
    core.reset_envs(np.arange(32))
    shielded = make_formation_core(1, map="dense", speed=30.0, autoreset=False)
    object.__setattr__(shielded, "config", FormationConfig(speed=30.0, shield=k, shape_shield=mode))
    rng = np.random.default_rng(11)
    # Perturbed exploring starts: some triangles in shape, some out of it, some near land or in the narrows.
    spread = rng.choice([2.0, 25.0], size=(32, 1))
    x = core.x + rng.uniform(-1, 1, core.x.shape) * spread
    y = core.y + rng.uniform(-1, 1, core.y.shape) * spread
    phi = core.phi + rng.uniform(-0.5, 0.5, core.phi.shape) * (spread > 2)
    on_water = ~shielded.raster.point_blocked(x, y).any(axis=1)
    x, y, phi = x[on_water], y[on_water], phi[on_water]
    got = shielded.shield_mask(x, y, phi)
    want = np.stack([_shape_reference(shielded, x[i], y[i], phi[i], k, 5.0, mode == "rigid") for i in range(len(x))])
    np.testing.assert_array_equal(got, want)
    assert got.any(axis=1).all()  # never empty
    in_shape = np.array([summed_range_error(shielded, x[i], y[i]) == 0 for i in range(len(x))])
    assert 0 < in_shape.mean() < 1  # both kinds of state are in the sample
    plain = make_formation_core(1, map="dense", speed=30.0, autoreset=False)
    object.__setattr__(plain, "config", FormationConfig(speed=30.0, shield=k))
    assert (got <= plain.shield_mask(x, y, phi)).all() and got.sum() < plain.shield_mask(x, y, phi).sum()


def test_an_in_shape_formation_in_open_water_is_only_offered_moves_that_keep_it():
    # The triangle with follower 1 - follower 2 at 55.9 px: turning the followers apart (follower 1 to starboard,
    # follower 2 to port) adds 2 x 30 sin 10 deg = 10.4 px across, beyond D3's 65 (66.2 px); every joint
    # action the shield keeps stays in range, and the three that turn all vessels alike (which translate the
    # triangle) are always kept.
    start = (100.0, 150.0, 0.0)
    cfg = FormationConfig(offsets=((-30.0, -25.0), (-20.0, 30.0)))
    core = make_formation_core(1, map=water(), start=start, goal=GOAL, autoreset=False, **SETTINGS, offsets=cfg.offsets)
    core.reset_envs(np.arange(1), start=start)
    d = np.hypot(core.x[0, 1] - core.x[0, 2], core.y[0, 1] - core.y[0, 2])
    assert d == pytest.approx(np.hypot(10.0, 55.0))
    mask = core.shield_mask(core.x, core.y, core.phi)[0]
    assert mask[[0, 13, 26]].all()
    apart = 9 * 1 + 3 * 0 + 2  # leader straight on, follower 1 -10 deg (starboard), follower 2 +10 deg (port)
    assert not mask[apart]
    for j in np.flatnonzero(mask):
        ph = core.phi[0] + np.deg2rad(VESSEL_ACTIONS_DEG[JOINT_TABLE[j]])
        nx, ny = core.x[0] + 30.0 * np.cos(ph), core.y[0] + 30.0 * np.sin(ph)
        assert summed_range_error(core, nx, ny) == 0.0


def test_out_of_shape_the_shield_asks_for_the_reform_pace():
    # Follower 2 dragged 20 px too far (leader - f2 at 65 px, D2 max 45): the kept joint actions each close the
    # summed error by at least 5 px, or, if none can, are the ones that close it most.
    start = (100.0, 150.0, 0.0)
    core = make_formation_core(1, map=water(), start=start, goal=GOAL, autoreset=False, **SETTINGS)
    x = np.array([[100.0, 70.0, 75.0]])
    y = np.array([[150.0, 140.0, 210.0]])
    phi = np.zeros((1, 3))
    now = summed_range_error(core, x[0], y[0])
    assert now > 10
    mask = core.shield_mask(x, y, phi)[0]
    after = np.empty(27)
    for j, turns in enumerate(JOINT_TABLE):
        ph = phi[0] + np.deg2rad(VESSEL_ACTIONS_DEG[turns])
        after[j] = summed_range_error(core, x[0] + 30.0 * np.cos(ph), y[0] + 30.0 * np.sin(ph))
    assert (after[mask] <= max(after.min(), now - 5.0) + 1e-9).all()
    assert mask.sum() >= 1 and not mask.all()


def test_the_shield_margin_keeps_its_px_from_land_where_it_can():
    # Land from y = 137 up (a coast along the track); follower 2 sails at y = 130. Turning it 10 deg to port puts
    # it at y = 130 + 30 sin 10 deg = 135.2: 1.8 px from land, clear for the exact shield, inside a 3 px margin.
    occ = np.zeros((300, 300), bool)
    occ[137:, :] = True
    grid = OccupancyGrid(occ, "coast")
    start = (100.0, 100.0, 0.0)
    for margin, masked in ((0, False), (3, True)):
        core = make_formation_core(
            1, map=grid, start=start, goal=GOAL, speed=30.0, autoreset=False, shield=1, shield_margin=margin
        )
        core.reset_envs(np.arange(1), start=start)
        mask = core.shield_mask(core.x, core.y, core.phi)[0]
        f2_port = JOINT_TABLE[:, 2] == 2
        assert not mask[f2_port].any() if masked else mask.all()
        assert mask[~f2_port].all()


def test_without_the_shield_the_shape_shield_and_margin_do_nothing():
    # A scenario that sets them (fig14a) trained with --shield 0: no mask, every joint action allowed.
    core = make_formation_core(4, map="simple", speed=30.0, shield=0, shape_shield="rigid", shield_margin=3)
    assert not core.shielded and core.mask.all()
    with pytest.raises(ValueError, match="shield_margin"):
        FormationConfig(shield=1, shield_margin=-1)


@pytest.mark.slow
def test_the_flexible_formation_learns_to_arrive_in_shape_on_the_one_obstacle_map(tmp_path):
    # The scenario's defaults (the rigid shape shield and the 3 px margin among them), seed 0: the greedy policy
    # arrives collision-free in shape, never leaves its ranges outside the narrows and keeps 3 px from land.
    import json

    from cli_helpers import run_cli

    run = tmp_path / "f"
    r = run_cli("train", "formation", "--scenario", "fig14a", "--seed", "0", "--episodes", "20000", "--out", str(run))
    assert r.returncode == 0, r.stderr
    r = run_cli("eval", str(run))
    assert r.returncode == 0, r.stderr
    m = json.loads((run / "eval.json").read_text())["metrics"]
    assert m["solved"] and m["reform"]["arrives_in_shape"] and m["reform"]["re_formed"]
    assert m["reform"]["fraction_in_shape_outside_narrows"] >= 0.8
    assert m["min_clearance_px"] >= 3.0
