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
    FormationConfig,
    FormationCore,
    FormationRewardConfig,
    joint_action,
)
from usvnav.envs.gym import make_formation_core
from usvnav.maps import MapError, OccupancyGrid, named_map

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
    }


@pytest.mark.parametrize(
    "name, speed, feasible",
    [
        ("simple", 30.0, True),
        ("intermediate", 30.0, True),
        ("complex", 30.0, True),
        ("dense", 30.0, False),
        ("intermediate", 50.0, False),
        ("complex", 50.0, False),
    ],
)
def test_where_a_rigid_triangle_can_go(name, speed, feasible):
    # The scenarios' premise: at 30 px/step the fixed shape can reach the goal on the 1-, 3- and 5-obstacle maps
    # and cannot on the dense map (Fig. 12d); at the paper's 50 px/step and 10 deg/step it cannot even on 3 or 5.
    steps = rigid_formation_path_steps(named_map(name), speed, FormationConfig().offsets)
    assert (steps is not None) == feasible
