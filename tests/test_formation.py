"""The formation MDP: joint actions, hand-computed rewards, APIs, and the geometry behind the scenarios."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import usvnav  # noqa: F401
from reference import rigid_formation_path_steps
from usvnav.envs import FORMATION_ID
from usvnav.envs.formation import (
    JOINT_TABLE,
    VESSEL_ACTIONS_DEG,
    VESSEL_NAMES,
    FormationConfig,
    FormationCore,
    FormationRewardConfig,
    joint_action,
)
from usvnav.envs.gym import make_formation_core
from usvnav.maps import MapError, OccupancyGrid, Scenario, named_map

GOAL = (280.0, 20.0)


def water(wall=None):
    occ = np.zeros((300, 300), bool)
    if wall is not None:
        col, y0, y1 = wall
        occ[y0:y1, col] = True
    return OccupancyGrid(occ, "water")


def step_once(action, grid=None, start=(100.0, 100.0, 0.0), goal=GOAL, goal_half=10.0, **kw):
    core = make_formation_core(
        1, map=grid or water(), start=start, goal=goal, goal_half=goal_half, speed=30.0, autoreset=False, **kw
    )
    core.reset_envs(np.arange(1), start=start)
    out = core.step(np.array([action]))
    return out, {k: float(v[0]) for k, v in out.terms.items()}


def test_joint_action_index_order():
    assert JOINT_TABLE.shape == (27, 3)
    np.testing.assert_array_equal(VESSEL_ACTIONS_DEG[JOINT_TABLE[0]], [-10, -10, -10])  # paper's "1"
    np.testing.assert_array_equal(VESSEL_ACTIONS_DEG[JOINT_TABLE[26]], [10, 10, 10])  # paper's "27"
    np.testing.assert_array_equal(VESSEL_ACTIONS_DEG[JOINT_TABLE[13]], [0, 0, 0])
    np.testing.assert_array_equal(VESSEL_ACTIONS_DEG[JOINT_TABLE[21]], [10, 0, -10])
    for j in range(27):
        assert joint_action(*JOINT_TABLE[j]) == j


def test_rigid_straight_step_hand_computed():
    # Leader (100, 100), f1 (70, 90), f2 (90, 130), heading 0, all straight: the triangle translates by 30 px.
    out, t = step_once(13, mode="fixed")
    assert t == pytest.approx(
        {
            "terminal": 0.0,
            "obstacle": 0.0,
            "distance": -0.046,  # -2e-4 * (150 + 80)
            "formation_distance": 0.0,
            "formation_position": 0.0,
            "action": 0.0,
            "progress": 0.0,  # off by default (the paper's MDP)
            "shape_error": 0.0,  # off by default
            "shape_nominal": 0.0,  # off by default
            "clearance": 0.0,  # off by default
            "arrival_in_shape": 0.0,  # off by default
        }
    )
    assert float(out.reward[0]) == pytest.approx(-0.046)
    assert not out.terminated[0]


@pytest.mark.parametrize("mode, action_term", [("fixed", -0.5), ("flexible", 0.0)])
def test_action_term_only_in_fixed_mode(mode, action_term):
    # Joint action 21: leader +10 deg, f1 straight, f2 -10 deg. Leader to (129.544233, 105.209445); pair
    # distances 33.23, 21.99, 39.90 px stay in range and the three position rules hold.
    out, t = step_once(21, mode=mode)
    assert t["action"] == action_term
    assert t["distance"] == pytest.approx(-0.0471330425, abs=1e-9)  # -2e-4 * (150.455767 + 85.209445)
    assert t["formation_distance"] == 0.0 and t["formation_position"] == 0.0
    assert float(out.reward[0]) == pytest.approx(-0.0471330425 + action_term, abs=1e-9)


def test_formation_distance_penalty_per_pair():
    # D3 = (30, 44): the start triangle has d(f1, f2) = 44.72 px, out of range, so the start is refused ...
    with pytest.raises(ValueError, match="D3"):
        step_once(13, ranges=((20, 45), (20, 45), (30, 44)))
    # ... and joint action 21 (f1-f2 shrinks to 39.90 px, L-f2 to 21.99 px) with D2 = (25, 45) breaks one pair.
    out, t = step_once(21, mode="flexible", ranges=((20, 45), (25, 45), (30, 65)))
    assert t["formation_distance"] == -0.35
    # With D1 = (20, 33) too, two pairs are out (L-f1 = 33.23 px): the penalty stacks.
    out, t = step_once(21, mode="flexible", ranges=((20, 33), (25, 45), (30, 65)))
    assert t["formation_distance"] == -0.70


def test_formation_position_rule_hand_computed():
    # f2 just above the leader (offset (-10, 2), D2 widened to admit 10.2 px); f2 turning -10 deg drops to
    # y = 96.79 < 100: rule "f2 above leader" breaks (one penalty), the other two hold.
    kw = {"offsets": ((-30.0, -10.0), (-10.0, 2.0)), "ranges": ((20, 45), (5, 45), (20, 65))}
    out, t = step_once(joint_action(1, 1, 0), mode="flexible", **kw)
    assert t["formation_position"] == -0.25
    assert t["formation_distance"] == 0.0
    out, t = step_once(13, mode="flexible", **kw)
    assert t["formation_position"] == 0.0


def test_progress_term_on_open_water_is_the_euclidean_gain():
    # No obstacles: the geodesic distance from the leader's cell centre to the goal square [270, 290] x [10, 30]
    # is Euclidean. Cell (100, 100) -> hypot(169.5, 70.5) = 183.577 px; after the 30 px step east cell (130, 100)
    # -> hypot(139.5, 70.5) = 156.303 px; gain 27.274 px (fast marching is within 0.2 px of it).
    out, t = step_once(13, rewards=FormationRewardConfig(progress=0.005))
    assert t["progress"] == pytest.approx(0.005 * 27.274, abs=0.005 * 0.3)
    assert float(out.reward[0]) == pytest.approx(-0.046 + t["progress"])


def test_progress_term_follows_the_geodesic_not_the_straight_line():
    # A wall at x = 200 from y = 0 to 250 separates the leader at (150, 60) from the goal at (280, 20): the way
    # round is over the wall's north end. Heading north gains about 30 * cos(15 deg) ~ 29 px of geodesic although
    # the L1 distance grows; heading south loses as much although the L1 distance shrinks.
    rc = FormationRewardConfig(progress=0.005)
    grid = water(wall=(200, 0, 250))
    _, north = step_once(13, grid=grid, start=(150.0, 60.0, np.pi / 2), rewards=rc)
    _, south = step_once(13, grid=grid, start=(150.0, 60.0, -np.pi / 2), rewards=rc)
    assert north["distance"] < south["distance"]  # the paper's L1 term prefers south ...
    assert 0.005 * 27 < north["progress"] <= 0.005 * 30  # ... the geodesic prefers north
    assert -0.005 * 30 <= south["progress"] < -0.005 * 27


def test_progress_coefficient_is_validated():
    with pytest.raises(ValueError, match="progress"):
        FormationRewardConfig(progress=-0.1)


def test_obstacle_term_stacks_per_vessel():
    # A wall at x = 115 for y in [95, 135]: the leader (y = 100, x 100 -> 130) and f2 (y = 130, x 90 -> 120)
    # cross it; f1 (y = 90) passes below it.
    out, t = step_once(13, grid=water(wall=(115, 95, 135)))
    assert out.collision[0] and out.terminated[0]
    assert t["obstacle"] == -40.0  # two vessels: 2 x r_obstacle


def test_minimum_separation_counts_as_collision():
    out, t = step_once(13, min_separation=32.0)  # L-f1 and L-f2 are 31.62 px apart: two pairs too close
    assert out.collision[0]
    assert t["obstacle"] == -40.0


def test_terminal_when_leader_enters_goal():
    out, t = step_once(13, start=(255.0, 30.0, 0.0), goal=(280.0, 30.0))
    assert out.success[0] and out.terminated[0]
    assert t["terminal"] == 20.0


def test_reward_defaults_respect_the_paper_orderings():
    r = FormationRewardConfig()
    max_distance = r.l_dist * (500 + 500)  # the leader's L1 distance term on a 500 x 500 map
    # eq. 16 (fixed) and eq. 17 (flexible)
    assert abs(r.obstacle) > abs(r.action) > abs(r.formation_distance) > abs(r.formation_position) > max_distance
    typical = 2 * abs(r.formation_distance) + abs(r.formation_position) + max_distance
    assert abs(r.obstacle) > typical / (1 - 0.9)  # two pairs and a rule broken for ever still beat a collision


def test_start_triangle_is_validated():
    with pytest.raises(ValueError, match="position rules"):
        make_formation_core(1, map="simple", offsets=((30.0, -10.0), (-10.0, 30.0)))  # f1 right of the leader
    with pytest.raises(MapError, match="follower_1"):
        make_formation_core(1, map="simple", start=(20.0, 460.0, 0.0))  # f1 at x = -10: off the map


@pytest.mark.parametrize("mode", ["fixed", "flexible"])
def test_check_env(mode):
    check_env(gym.make(FORMATION_ID, map="complex", mode=mode).unwrapped)


def test_vector_env_and_batched_core_match_single_env():
    n = 6
    venv = gym.make_vec(FORMATION_ID, num_envs=n, vectorization_mode="vector_entry_point", map="simple")
    single = gym.make(FORMATION_ID, map="simple").unwrapped
    venv.reset(seed=0)
    single.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = rng.integers(0, 27, n)
        a[0] = 13 if rng.random() < 0.7 else a[0]
        vobs, vr, vterm, vtrunc, _ = venv.step(a)
        o, r, term, trunc, _ = single.step(int(a[0]))
        assert r == pytest.approx(vr[0])
        assert term == vterm[0]
        if term or trunc:
            o, _ = single.reset()
        np.testing.assert_allclose(vobs[0], o)


def test_pettingzoo_parallel_api():
    from pettingzoo.test import parallel_api_test

    from usvnav.envs.pettingzoo import parallel_env

    parallel_api_test(parallel_env(map="simple", mode="fixed"), num_cycles=300)


def test_pettingzoo_view_assembles_the_joint_action():
    from usvnav.envs.pettingzoo import parallel_env

    env = parallel_env(map="simple")
    env.reset(seed=0)
    core = FormationCore(named_map("simple"), 1, FormationConfig(), autoreset=False)
    core.reset_envs(np.arange(1))
    obs, rew, term, trunc, info = env.step({"leader": 2, "follower_1": 1, "follower_2": 0})
    out = core.step(np.array([21]))
    np.testing.assert_array_equal(obs["leader"], out.obs[0])
    assert rew["follower_2"] == pytest.approx(float(out.reward[0]))
    assert set(info["leader"]["reward_terms"]) == {
        "terminal",
        "obstacle",
        "distance",
        "formation_distance",
        "formation_position",
        "action",
        "progress",
        "shape_error",
        "shape_nominal",
        "clearance",
        "arrival_in_shape",
    }


@pytest.mark.parametrize(
    "name, speed, feasible",
    [
        ("simple", 30.0, True),
        ("intermediate", 30.0, True),
        ("complex", 30.0, True),
        ("dense", 30.0, False),
        ("dense", 20.0, False),  # the dense scenarios' speed (DENSE_SPEED)
        ("intermediate", 50.0, False),
        ("complex", 50.0, False),
    ],
)
def test_where_a_rigid_triangle_can_go(name, speed, feasible):
    # The scenarios' premise: at 30 px/step the fixed shape can reach the goal on the 1-, 3- and 5-obstacle maps
    # and cannot on the dense map (Fig. 12d); at the paper's 50 px/step and 10 deg/step it cannot even on 3 or 5.
    steps = rigid_formation_path_steps(named_map(name), speed, FormationConfig().offsets)
    assert (steps is not None) == feasible


def test_exploring_starts_are_clear_of_land_and_head_towards_the_goal():
    # Open water, goal square [270, 290] x [10, 30]: the geodesic runs straight to the square, so each start heads
    # at the bearing of the square's nearest point, within the +- 30 deg spread (1 deg for the discrete gradient).
    core = make_formation_core(
        64, map=water(), start=(100.0, 100.0, 0.0), goal=GOAL, goal_half=10.0, speed=30.0, random_start=True
    )
    core.rng = np.random.default_rng(3)
    core.reset_envs(np.arange(64))
    lx, ly = core.x[:, 0], core.y[:, 0]
    nx, ny = np.clip(lx, 270, 290), np.clip(ly, 10, 30)
    far = np.hypot(nx - lx, ny - ly) > 20
    bearing = np.arctan2(ny - ly, nx - lx)
    off = np.degrees(np.abs((core.phi[:, 0] - bearing + np.pi) % (2 * np.pi) - np.pi))
    assert far.sum() > 50 and off[far].max() <= 31.0
    assert off[far].max() > 15.0  # the spread is used, not a constant heading
    assert (core.phi == core.phi[:, :1]).all()
    for v in range(3):  # every vessel 10 px clear of the map edge (the open map's only "land")
        assert (core.x[:, v] > 10).all() and (core.x[:, v] < 290).all()
        assert (core.y[:, v] > 10).all() and (core.y[:, v] < 290).all()


def test_exploring_starts_with_a_lattice_are_states_the_coupled_shield_can_keep():
    # On `dense` with the viability lattice: every start heads along one of the lattice's bins (so the lattice
    # stays exact in heading for the whole episode), the leader can reach the goal on the lattice, and each
    # follower has clear water for as long as the leader needs: the states the shield can always keep.
    from usvnav.envs.viability import MAX_STEPS

    cfg = FormationConfig(speed=30.0, random_start=True, shield=1, viability=10)
    core = FormationCore(named_map("dense"), 64, cfg)
    core.rng = np.random.default_rng(5)
    core.reset_envs(np.arange(64))
    vt = core._viability
    bins = (core.phi - vt.offset) / np.deg2rad(10.0)
    np.testing.assert_allclose(bins, np.round(bins), atol=1e-9)
    to_go = vt.steps_to_goal(core.x[:, 0], core.y[:, 0], core.phi[:, 0])
    afloat = vt.survival(core.x[:, 1:], core.y[:, 1:], core.phi[:, 1:])
    ok = (to_go < MAX_STEPS) & (afloat >= np.minimum(to_go, vt.horizon)[:, None]).all(axis=1)
    assert ok.mean() >= 0.95  # a few may survive the 8 redraw rounds unfixed
    assert len(np.unique(np.round(core.phi[:, 0], 6))) > 3  # the heading spread is still used


def shield_reference(core, x, y, phi, k):
    """Brute force of the shield: enumerate every vessel's 3^k heading sequences one segment at a time."""
    import itertools

    cfg, (gx, gy), h = core.config, core.scenario.goal, core.scenario.goal_half
    from usvnav.maps.geometry import segment_hits_box

    def seq_ok(v, first):
        for rest in itertools.product(range(3), repeat=k - 1):
            px, py, ph, ok = x[v], y[v], phi[v], True
            for a in (first, *rest):
                ph = ph + np.deg2rad(VESSEL_ACTIONS_DEG[a])
                qx, qy = px + cfg.speed * np.cos(ph), py + cfg.speed * np.sin(ph)
                if core.raster.segment_blocked(np.array([px]), np.array([py]), np.array([qx]), np.array([qy]))[0]:
                    ok = False
                    break
                if v == 0 and segment_hits_box(np.array(px), np.array(py), np.array(qx), np.array(qy), gx, gy, h):
                    break  # the episode ends in the goal area
                px, py = qx, qy
            if ok:
                return True
        return False

    safe = np.array([[seq_ok(v, a) for a in range(3)] for v in range(3)])
    n_safe = np.zeros(27, int)
    finishes = np.zeros(27, bool)
    for j, (a0, a1, a2) in enumerate(JOINT_TABLE):
        ph = phi + np.deg2rad(VESSEL_ACTIONS_DEG[[a0, a1, a2]])
        nx, ny = x + cfg.speed * np.cos(ph), y + cfg.speed * np.sin(ph)
        apart = all(np.hypot(nx[i] - nx[m], ny[i] - ny[m]) >= cfg.min_separation for i, m in ((0, 1), (0, 2), (1, 2)))
        n_safe[j] = 3 * apart + safe[0, a0] + safe[1, a1] + safe[2, a2]
        # A step that takes the leader into the goal area ends the episode: allowed whenever it is clear itself.
        clear = not core.raster.segment_blocked(x, y, nx, ny).any()
        arrives = segment_hits_box(np.array(x[0]), np.array(y[0]), np.array(nx[0]), np.array(ny[0]), gx, gy, h)
        finishes[j] = bool(apart and clear and arrives)
    # All three safe and apart where possible, else the joint actions safe for the most vessels.
    return (n_safe == n_safe.max()) | finishes


@pytest.mark.parametrize("k", [1, 2, 3])
def test_shield_mask_matches_brute_force(k):
    core = make_formation_core(24, map="dense", speed=30.0, random_start=True)
    core.rng = np.random.default_rng(k)
    core.reset_envs(np.arange(24))
    shielded = make_formation_core(1, map="dense", speed=30.0, autoreset=False)
    object.__setattr__(shielded, "config", FormationConfig(speed=30.0, shield=k))
    rng = np.random.default_rng(7)
    # Random poses near obstacles: perturb the exploring starts' followers so they split up.
    x = core.x + rng.uniform(-15, 15, core.x.shape)
    y = core.y + rng.uniform(-15, 15, core.y.shape)
    phi = core.phi + rng.uniform(-1.0, 1.0, core.phi.shape)
    on_water = ~shielded.raster.point_blocked(x, y).any(axis=1)  # a live state never has a vessel on land
    x, y, phi = x[on_water], y[on_water], phi[on_water]
    assert len(x) >= 20
    got = shielded.shield_mask(x, y, phi)
    want = np.stack([shield_reference(shielded, x[i], y[i], phi[i], k) for i in range(len(x))])
    np.testing.assert_array_equal(got, want)
    assert 0 < got.mean() < 1  # the sample holds both allowed and masked actions


def test_shield_keeps_the_followers_safe_when_the_leader_cannot_escape():
    # A wall 25 px ahead of the leader across its lane: whichever way it turns (+-10 deg) the leader hits it in
    # this step, so no joint action is safe for all three; the shield then allows the ones safe for the
    # followers (here all 27: the followers are clear either way) rather than none.
    out, _ = step_once(13, grid=water(wall=(125, 60, 140)))
    assert out.collision[0]
    core = make_formation_core(
        1, map=water(wall=(125, 60, 140)), start=(100.0, 100.0, 0.0), goal=GOAL, speed=30.0, autoreset=False
    )
    object.__setattr__(core, "config", FormationConfig(speed=30.0, shield=1))
    core.reset_envs(np.arange(1), start=(100.0, 100.0, 0.0))
    mask = core.shield_mask(core.x, core.y, core.phi)[0]
    assert mask.all()  # nothing escapes: the shield falls back to allowing everything


def test_viability_table_sees_walls_the_exact_shield_cannot():
    # A wall across the whole map at x = 200: a vessel at x = 80 heading straight at it (0 deg) at 30 px/step
    # needs ~6 steps to turn 90 deg, and reaches the wall in 4: doomed, although a 3-step lookahead sees clear
    # water. Heading north along the wall it is viable; on land never; a horizon is monotone.
    from usvnav.envs.viability import ViabilityTable
    from usvnav.maps import Scenario

    occ = np.zeros((600, 600), bool)
    occ[:, 400:] = True
    grid = OccupancyGrid(occ, "wall")
    sc = Scenario((50.0, 300.0, 0.0), (30.0, 30.0), 10.0)
    v8 = ViabilityTable(grid, sc, 30.0, 8)
    assert not v8.viable(np.array(280.0), np.array(300.0), np.array(0.0))  # 120 px from the wall, head on
    assert v8.viable(np.array(280.0), np.array(300.0), np.array(np.pi))  # heading away: 280 px of open water
    assert not v8.viable(np.array(450.0), np.array(300.0), np.array(np.pi))  # on land
    v2 = ViabilityTable(grid, sc, 30.0, 2)
    assert v2.viable(np.array(280.0), np.array(300.0), np.array(0.0))  # 2 steps ahead are still clear
    assert (v8.table <= v2.table).all()  # viable for 8 steps => viable for 2
    start = (280.0, 300.0, 0.0)
    core = make_formation_core(1, map=grid, start=start, goal=(30.0, 30.0), speed=30.0, autoreset=False)
    object.__setattr__(core, "config", FormationConfig(speed=30.0, shield=3))
    core.reset_envs(np.arange(1), start=start)
    assert core.shield_mask(core.x, core.y, core.phi)[0].sum() > 1  # the exact 3-step shield allows actions
    object.__setattr__(core, "config", FormationConfig(speed=30.0, shield=3, viability=8))
    object.__setattr__(core, "_viability", v8)
    assert core.shield_mask(core.x, core.y, core.phi)[0].all()  # doomed: nothing is safe, the fallback


def test_viability_table_is_conservative_against_the_exact_search():
    # Sampled cell-centre poses the table calls viable for 6 steps: the exact continuous-pose search (the
    # environment's own segment test; a branch that enters the goal area has arrived) finds a clear 6-step
    # heading sequence for (nearly) all of them.
    from usvnav.envs.viability import ViabilityTable
    from usvnav.maps.geometry import CollisionRaster, segment_hits_box

    grid = named_map("dense")
    vt = ViabilityTable(grid, grid.scenario, 30.0, 6)
    raster = CollisionRaster.build(grid)
    rng = np.random.default_rng(0)
    hb, iy, ix = np.nonzero(vt.table)
    pick = rng.choice(hb.size, 150, replace=False)
    turns = np.deg2rad([-10.0, 0.0, 10.0])
    survived = 0
    gx, gy, gh = grid.scenario.goal[0], grid.scenario.goal[1], grid.scenario.goal_half
    for k in pick:
        f = np.array([[(ix[k] + 0.5) * vt.cell, (iy[k] + 0.5) * vt.cell, vt.offset + np.deg2rad(10.0) * hb[k]]])
        for _ in range(6):
            ph = (f[:, 2:3] + turns).ravel()
            x0, y0 = np.repeat(f[:, 0], 3), np.repeat(f[:, 1], 3)
            x1, y1 = x0 + 30 * np.cos(ph), y0 + 30 * np.sin(ph)
            ok = ~raster.segment_blocked(x0, y0, x1, y1)
            if (ok & segment_hits_box(x0, y0, x1, y1, gx, gy, gh)).any():
                break  # arrived
            f = np.stack([x1, y1, ph], 1)[ok]
            if len(f) == 0:
                break
            key = np.round(f[:, 0]).astype(np.int64) * 100_000 + np.round(f[:, 1]).astype(np.int64) * 100
            f = f[np.unique(key * 1000 + np.round(np.rad2deg(f[:, 2])).astype(np.int64), return_index=True)[1]]
        survived += len(f) > 0
    assert survived >= 147  # >= 98%


class _FakeLattice:
    """Stands in for a ViabilityTable: the leader's steps to go and a follower's clear steps are read from the
    heading turn (-10, 0, +10 deg -> 0, 1, 2) of the queried pose, so the shield's coupling can be checked by hand."""

    horizon = 6

    def __init__(self, start_phi, to_go, afloat):
        self.start_phi, self.to_go, self.afloat = start_phi, np.asarray(to_go), np.asarray(afloat)

    def _turn(self, phi):
        return np.rint(np.rad2deg(np.asarray(phi) - self.start_phi) / 10.0).astype(int) + 1

    def steps_to_goal(self, x, y, phi):
        return self.to_go[self._turn(phi)].astype(float)

    def leader_needs(self, x, y, phi):  # the real rule, on the fake's steps to go
        from usvnav.envs.viability import ViabilityTable

        return ViabilityTable.leader_needs(self, x, y, phi)

    def survival(self, x, y, phi):
        vessel = np.broadcast_to(np.arange(np.shape(phi)[-2])[:, None], np.shape(phi))  # followers 0, 1
        return self.afloat[vessel, self._turn(phi)]


def test_viability_shield_couples_the_followers_to_the_leaders_time_to_go():
    from usvnav.envs.viability import MAX_STEPS

    # Open water, so the exact shield allows everything; the lattice says: the leader needs 4 more steps after
    # turning -10 deg, 9 straight on, and cannot reach the goal after +10 deg; follower 1 has 3 / 5 / 8 clear
    # steps after its three turns, follower 2 has 6 / 0 / 2. A follower must last min(horizon 6, to go) steps.
    start = (100.0, 150.0, 0.0)
    core = make_formation_core(1, map=water(), start=start, goal=GOAL, speed=30.0, autoreset=False)
    object.__setattr__(core, "config", FormationConfig(speed=30.0, shield=1, viability=6))
    lattice = _FakeLattice(0.0, to_go=[4, 9, MAX_STEPS], afloat=[[3, 5, 8], [6, 0, 2]])
    object.__setattr__(core, "_viability", lattice)
    core.reset_envs(np.arange(1), start=start)
    mask = core.shield_mask(core.x, core.y, core.phi)[0]
    want = np.zeros(27, bool)
    for a, (al, a1, a2) in enumerate(JOINT_TABLE):
        need = {0: 4, 1: 6}.get(al)  # min(horizon, to go); after a left turn the leader is lost
        want[a] = need is not None and lattice.afloat[0][a1] >= need and lattice.afloat[1][a2] >= need
    assert want.sum() == 3  # leader -10 with f1 0 or +10 and f2 -10; leader straight with f1 +10 and f2 -10
    np.testing.assert_array_equal(mask, want)


def _exact_clear_steps(raster, x, y, phi, speed, cap):
    """Brute force: the most steps (<= cap) some heading sequence of one vessel stays clear of land (continuous
    poses, the environment's own segment test, duplicates merged at 0.01 px / 0.01 deg)."""
    turns = np.deg2rad([-10.0, 0.0, 10.0])
    f = np.array([[x, y, phi]])
    for k in range(cap):
        ph = (f[:, 2:3] + turns).ravel()
        x0, y0 = np.repeat(f[:, 0], 3), np.repeat(f[:, 1], 3)
        x1, y1 = x0 + speed * np.cos(ph), y0 + speed * np.sin(ph)
        ok = ~raster.segment_blocked(x0, y0, x1, y1)
        f = np.stack([x1, y1, ph], 1)[ok]
        if len(f) == 0:
            return k
        f = np.unique(np.round(f * np.array([100.0, 100.0, 5729.6])), axis=0, return_index=True)[1]
        f = np.stack([x1, y1, ph], 1)[ok][f]
    return cap


def test_survival_in_a_dead_end_channel_matches_brute_force():
    # A 21 px channel along y = 300 ending in land at x = 300: heading east from x = 45 a vessel cannot turn
    # round (172 px radius), so it has exactly 8 clear steps (x = 75 ... 285); the 1 px lattice says so too.
    from usvnav.envs.viability import ViabilityTable
    from usvnav.maps.geometry import CollisionRaster

    occ = np.ones((600, 600), bool)
    occ[290:311, :300] = False
    grid = OccupancyGrid(occ, "channel")
    sc = Scenario((45.5, 300.5, 0.0), (550.0, 550.0), 10.0)
    table = ViabilityTable(grid, sc, 30.0, 12, cell=1.0, inflate=2)
    exact = _exact_clear_steps(CollisionRaster.build(grid), 45.5, 300.5, 0.0, 30.0, 12)
    assert exact == 8
    assert table.survival(np.array([45.5]), np.array([300.5]), np.array([0.0]))[0] == exact
    assert table.survival(np.array([135.5]), np.array([300.5]), np.array([0.0]))[0] == exact - 3
    assert table.survival(np.array([45.5]), np.array([320.5]), np.array([0.0]))[0] == 0  # on land


def test_survival_is_conservative_against_the_exact_search():
    # Sampled cell-centre poses on `dense`: the 1 px lattice's clear steps (horizon 10) never exceed what the
    # exact continuous search finds for nearly all of them (the goal is no refuge here).
    from usvnav.envs.viability import ViabilityTable
    from usvnav.maps.geometry import CollisionRaster

    grid = named_map("dense")
    table = ViabilityTable(grid, grid.scenario, 30.0, 10, cell=1.0, inflate=2)
    raster = CollisionRaster.build(grid)
    rng = np.random.default_rng(1)
    hb, iy, ix = np.nonzero(table.survive > 0)
    pick = rng.choice(hb.size, 120, replace=False)
    over = 0
    for k in pick:
        x, y, phi = ix[k] + 0.5, iy[k] + 0.5, table.offset + np.deg2rad(10.0) * hb[k]
        claimed = int(table.survive[hb[k], iy[k], ix[k]])
        over += _exact_clear_steps(raster, x, y, phi, 30.0, claimed) < claimed
    assert over <= 2


def test_trajectory_grid_figure(tmp_path):
    # Two formation rollouts side by side (the README's fixed-vs-flexible panels) on the Agg backend.
    from PIL import Image

    from usvnav.evaluation.plots import plot_trajectory_grid

    grid = named_map("simple")
    s = grid.scenario
    path = [[s.start[0] + 30 * t, s.start[1] - 30 * t, -0.78] for t in range(5)]
    rollout = {
        "map": "simple",
        "goal": list(s.goal),
        "goal_half": s.goal_half,
        "success": False,
        "collision": False,
        "steps": 4,
        "vessels": [
            {"name": n, "path": [[x + dx, y, p] for x, y, p in path]} for n, dx in zip(VESSEL_NAMES, (0, -20, 10))
        ],
    }
    out = tmp_path / "grid.png"
    plot_trajectory_grid([(grid, rollout, "fixed"), (grid, rollout, "flexible"), (grid, rollout, "x")], out, ncols=3)
    w, h = Image.open(out).size
    assert w > 2.5 * h  # three panels in one row


def test_turning_aware_steps_to_go():
    # Open water, goal square [485, 515] x [285, 315], 30 px/step: from (200, 300) heading at it the goal is
    # 285 px away, 10 steps (lattice: +-1); heading away the vessel must first turn 180 deg, 18 turns of 10 deg,
    # so at least 18 steps. The turning-aware progress term credits one step's speed for a straight step.
    from usvnav.envs.viability import ViabilityTable
    from usvnav.maps import Scenario

    grid = OccupancyGrid(np.zeros((600, 600), bool), "open")
    sc = Scenario((200.0, 300.0, 0.0), (500.0, 300.0), 15.0)
    vt = ViabilityTable(grid, sc, 30.0, 0)
    towards = float(vt.steps_to_goal(np.array(200.0), np.array(300.0), np.array(0.0)))
    away = float(vt.steps_to_goal(np.array(200.0), np.array(300.0), np.array(np.pi)))
    assert 9 <= towards <= 11
    assert away >= 18
    assert float(vt.steps_to_goal(np.array(500.0), np.array(300.0), np.array(0.0))) == 0.0  # in the goal area
    rc = FormationRewardConfig(progress=0.005)
    core = make_formation_core(
        1, map=grid, start=(200.0, 300.0, 0.0), goal=(500.0, 300.0), goal_half=15.0, speed=30.0, autoreset=False
    )
    object.__setattr__(core, "config", FormationConfig(speed=30.0, rewards=rc, progress_metric="turning"))
    object.__setattr__(core, "_turning", vt)
    core.reset_envs(np.arange(1), start=(200.0, 300.0, 0.0))
    out = core.step(np.array([13]))
    assert float(out.terms["progress"][0]) == pytest.approx(0.005 * 30.0 * 1.0)  # one step closer


@pytest.mark.parametrize("share", [0.0, 0.5, 1.0])
def test_random_start_share_starts_the_rest_at_the_scenario_start(share):
    core = make_formation_core(200, map="intermediate", speed=30.0, random_start=True, random_start_share=share)
    core.reset(seed=1)
    x, y, phi = core.triangle(core.scenario.start)
    at_start = (core.x == x).all(axis=1) & (core.y == y).all(axis=1) & (core.phi == phi).all(axis=1)
    if share in (0.0, 1.0):
        assert at_start.all() == (share == 0.0) and at_start.any() == (share == 0.0)
    else:
        assert 0.35 < at_start.mean() < 0.65


def test_a_robust_lattice_keeps_its_promise_for_every_pose_of_a_cell_not_only_its_centre():
    # The coupled shield needs: a pose the table rates k steps afloat has a turn whose real next pose is rated at
    # least k - 1. Poses drawn anywhere in their cells on `dense` (20 px/step, 3 px cells): the centre-only table
    # breaks it (what let shielded formations collide, docs/results/shield_invariant.md), the robust one never.
    from usvnav.envs.viability import TURNS_BINS, ViabilityTable
    from usvnav.sea.kinematics import advance

    grid = named_map("dense")
    rng = np.random.default_rng(3)
    broken = {}
    for robust in (False, True):
        table = ViabilityTable(grid, grid.scenario, 20.0, 10, cell=3.0, inflate=3, robust=robust)
        hb, iy, ix = np.nonzero(table.survive > 0)
        pick = rng.choice(hb.size, 20_000)
        x = (ix[pick] + rng.uniform(0.0, 1.0, pick.size)) * table.cell
        y = (iy[pick] + rng.uniform(0.0, 1.0, pick.size)) * table.cell
        phi = table.offset + np.deg2rad(10.0) * hb[pick]
        rated = table.survival(x, y, phi)
        nx, ny, nphi = advance(
            x[:, None], y[:, None], phi[:, None], np.deg2rad(10.0) * np.array(TURNS_BINS)[None, :], 20.0
        )
        best = table.survival(nx, ny, nphi).max(axis=1)
        broken[robust] = int((best < rated - 1).sum())
    assert broken[False] > 0 and broken[True] == 0, broken
