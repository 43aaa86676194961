"""The single-USV MDP: hand-computed rewards, the Gymnasium API, batching and determinism."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import usvnav  # noqa: F401  (registers the ids)
from usvnav.envs import SINGLE_ID, SingleRewardConfig
from usvnav.envs.gym import SingleUSVEnv, make_single_core
from usvnav.maps import MapError, OccupancyGrid
from usvnav.sea.kinematics import advance, wrap_angle


def open_water(h=200, w=500, wall_col=None):
    occ = np.zeros((h, w), bool)
    if wall_col is not None:
        occ[50:150, wall_col] = True  # a wall with water around its ends, so the goal stays reachable
    return OccupancyGrid(occ, "water")


def one_step(grid, start, action, goal=(400.0, 100.0), goal_half=20.0, speed=30.0, **kw):
    core = make_single_core(
        1, map=grid, start=start, goal=goal, goal_half=goal_half, speed=speed, autoreset=False, **kw
    )
    core.reset_envs(np.arange(1), start=start)
    return core.step(np.array([action]))


def test_heading_and_distance_terms_hand_computed():
    # +20 deg from heading 0 at (100, 100), v = 30: phi' = 0.349066 rad, next = (128.190779, 110.260604).
    out = one_step(open_water(), (100.0, 100.0, 0.0), action=8)
    t = {k: float(v[0]) for k, v in out.terms.items()}
    # -0.01 * 0.349066 - 0.05 * 0.349066 (the bearing to the goal is 0)
    assert t["heading"] == pytest.approx(-0.020943951, abs=1e-9)
    # -0.001 * hypot(400 - 128.190779, 100 - 110.260604)
    assert t["distance"] == pytest.approx(-0.272002818, abs=1e-9)
    assert t["terminal"] == 0.0 and t["obstacle"] == 0.0 and t["safety"] == 0.0
    assert float(out.reward[0]) == pytest.approx(-0.292946769, abs=1e-9)
    assert not out.terminated[0] and not out.truncated[0]


def test_obstacle_and_safety_terms_hand_computed():
    # A wall in column 120 (x in [120, 121]); straight on from x = 100 to x = 130 crosses it.
    out = one_step(open_water(wall_col=120), (100.0, 100.0, 0.0), action=6)
    t = {k: float(v[0]) for k, v in out.terms.items()}
    assert t["obstacle"] == -10.0
    assert t["safety"] == -0.5  # the wall lies in the 21 px window centred on (130, 100)
    assert t["distance"] == pytest.approx(-0.27)  # -0.001 * 270
    assert t["heading"] == 0.0
    assert float(out.reward[0]) == pytest.approx(-10.77)
    assert out.collision[0] and out.terminated[0] and not out.success[0]


def test_route_collision_without_endpoint_collision():
    # Fig. 4c: both ends on water, the 1-px wall in between.
    out = one_step(open_water(wall_col=115), (100.0, 100.0, 0.0), action=6, speed=50)
    assert out.collision[0] and float(out.terms["obstacle"][0]) == -10.0


def test_safety_near_map_edge_counts_off_map_as_obstacle():
    out = one_step(open_water(), (100.0, 8.0, 0.0), action=6)  # next (130, 8): window reaches y < 0
    assert float(out.terms["safety"][0]) == -0.5
    out = one_step(open_water(), (100.0, 12.0, 0.0), action=6)  # window rows 2..22: inside the map
    assert float(out.terms["safety"][0]) == 0.0


def test_terminal_term_hand_computed():
    out = one_step(open_water(), (370.0, 100.0, 0.0), action=6)  # lands on the goal point (400, 100)
    assert out.success[0] and out.terminated[0]
    assert float(out.terms["terminal"][0]) == 10.0
    assert float(out.terms["distance"][0]) == 0.0
    assert float(out.reward[0]) == 10.0


def test_goal_area_cannot_be_jumped_over():
    out = one_step(open_water(), (350.0, 100.0, 0.0), action=6, goal_half=5.0, speed=100.0)
    assert out.success[0]  # (450, 100) is past the 10 px box, but the step's segment crossed it


def test_fixed_arrival_heading():
    rw = SingleRewardConfig(arrival_heading=math.pi / 2)
    out = one_step(open_water(), (100.0, 100.0, 0.0), action=6, rewards=rw)
    assert float(out.terms["heading"][0]) == pytest.approx(-0.05 * math.pi / 2)


def test_kinematics_and_wrap():
    x, y, phi = advance(np.array([0.0]), np.array([0.0]), np.array([math.pi - 0.1]), np.array([0.2]), 10.0)
    assert phi[0] == pytest.approx(-math.pi + 0.1)
    assert x[0] == pytest.approx(10 * math.cos(math.pi + 0.1)) and y[0] == pytest.approx(10 * math.sin(math.pi + 0.1))
    w = wrap_angle(np.array([math.pi, -math.pi, 3 * math.pi, 0.0]))
    assert w.tolist() == pytest.approx([math.pi, math.pi, math.pi, 0.0])


def test_truncation_is_not_termination():
    core = make_single_core(
        1, map=open_water(), start=(50.0, 100.0, math.pi / 2), goal=(400.0, 100.0), max_episode_steps=3, autoreset=False
    )
    core.reset_envs(np.arange(1), start=(50.0, 100.0, 0.0))
    for _ in range(2):
        out = core.step(np.array([6]))
        assert not out.truncated[0]
    out = core.step(np.array([0]))  # turn away
    assert out.truncated[0] and not out.terminated[0]


def test_check_env_passes():
    env = gym.make(SINGLE_ID, map="complex", speed=30)
    check_env(env.unwrapped)
    env = gym.make(SINGLE_ID, map="simple", speed=50, random_start=True)
    check_env(env.unwrapped)


def test_make_with_map_name_and_file(tmp_path):
    from usvnav.maps import named_map, save_png

    save_png(named_map("intermediate"), tmp_path / "m.png")
    env = gym.make(SINGLE_ID, map=str(tmp_path / "m.png"), speed=30, start=(40, 460, 0), goal=(460, 40))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3,) and env.action_space.n == 13


def test_info_and_reset_options():
    env = gym.make(SINGLE_ID, map="complex", speed=30)
    obs, _ = env.reset(seed=1, options={"start": (100.0, 50.0, 0.5)})
    np.testing.assert_allclose(obs, [100 / 500, 50 / 500, 0.5 / math.pi], rtol=1e-6)
    _, r, term, trunc, info = env.step(6)
    assert set(info["reward_terms"]) == {"terminal", "obstacle", "heading", "distance", "safety"}
    assert r == pytest.approx(sum(info["reward_terms"].values()))
    assert {"success", "collision"} <= set(info)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"start": (-5.0, 10.0, 0.0)}, "off the"),
        ({"start": (250.0, 250.0, 0.0)}, "on land"),
        ({"goal": (250.0, 250.0)}, "goal (250, 250) is on land"),
        ({"speed": -3.0}, "speed"),
        ({"speed": float("nan")}, "speed"),
        ({"goal_half": 400.0}, "too large"),
    ],
)
def test_bad_input_raises_value_error_naming_it(kwargs, needle):
    with pytest.raises(ValueError, match=None) as exc:
        gym.make(SINGLE_ID, map="simple", **kwargs)
    assert needle in str(exc.value)


def test_unreachable_goal_is_an_error():
    occ = np.zeros((100, 100), bool)
    occ[:, 50] = True
    with pytest.raises(MapError, match="unreachable"):
        make_single_core(1, map=OccupancyGrid(occ), start=(10.0, 10.0, 0.0), goal=(90.0, 90.0))


def test_reset_option_start_on_land_is_an_error():
    env = gym.make(SINGLE_ID, map="simple")
    with pytest.raises(ValueError, match="on land"):
        env.reset(options={"start": (250.0, 250.0, 0.0)})


def test_vector_env_matches_single_envs_and_autoresets():
    n = 8
    venv = gym.make_vec(SINGLE_ID, num_envs=n, vectorization_mode="vector_entry_point", map="complex", speed=50)
    singles = [SingleUSVEnv(map="complex", speed=50) for _ in range(n)]
    obs, _ = venv.reset(seed=0)
    for e in singles:
        e.reset(seed=0)
    rng = np.random.default_rng(3)
    saw_done = False
    for _ in range(60):
        a = rng.integers(0, 13, n)
        vobs, vr, vterm, vtrunc, vinfo = venv.step(a)
        for i, e in enumerate(singles):
            o, r, term, trunc, info = e.step(int(a[i]))
            assert r == pytest.approx(vr[i])
            assert term == vterm[i] and trunc == vtrunc[i]
            if term or trunc:
                saw_done = True
                np.testing.assert_allclose(vinfo["final_obs"][i], o)
                o, _ = e.reset()
            np.testing.assert_allclose(vobs[i], o)
    assert saw_done


def test_same_seed_same_rollout_with_random_starts():
    def rollout(seed):
        venv = gym.make_vec(SINGLE_ID, num_envs=16, vectorization_mode="vector_entry_point", random_start=True)
        obs, _ = venv.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(40):
            obs, r, *_ = venv.step(rng.integers(0, 13, 16))
            out.append(obs)
        return np.stack(out)

    np.testing.assert_array_equal(rollout(5), rollout(5))
    assert not np.array_equal(rollout(5), rollout(6))
