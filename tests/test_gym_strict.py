"""The Gymnasium and PettingZoo faces are strict: no silent truncation of actions, seeds as SyncVectorEnv takes
them, the native vector env and SyncVectorEnv step alike (random starts included), final_info present."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from usvnav.envs.pettingzoo import FormationParallelEnv

SINGLE = "usvnav/SingleUSV-v0"


@pytest.mark.parametrize("bad", [2.5, 12.9, "3", True, np.bool_(False), -1, 13, np.float32(3.0)])
def test_env_step_rejects_what_is_not_an_action(bad):
    env = gym.make(SINGLE, disable_env_checker=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="invalid"):
        env.step(bad)
    for good in (3, np.int64(3), np.array(3)):  # integers of any kind are actions
        env.step(good)


def test_vector_env_rejects_float_bool_and_wrong_shape_actions():
    venv = gym.make_vec(SINGLE, num_envs=4, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    for bad in (np.full(4, 2.5), np.ones(4, bool), np.full(4, 13), np.zeros(3, np.int64), ["3"] * 4):
        with pytest.raises(ValueError):
            venv.step(np.asarray(bad))
    venv.step(np.full(4, 6, np.int32))


def test_vector_env_seeds_as_syncvectorenv_and_checks_a_seed_list():
    venv = gym.make_vec(SINGLE, num_envs=4, vectorization_mode="vector_entry_point", random_start=True)
    a, _ = venv.reset(seed=[10, 11, 12, 13])
    b, _ = venv.reset(seed=10)  # an int s seeds sub-env i with s + i
    np.testing.assert_array_equal(a, b)
    c, _ = venv.reset(seed=[13, 12, 11, 10])
    np.testing.assert_array_equal(c, a[::-1])
    with pytest.raises(ValueError, match="list of 4 seeds, got a list of 3"):
        venv.reset(seed=[0, 1, 2])


@pytest.mark.parametrize(
    "env_id, kwargs, n_actions",
    [
        (SINGLE, {"random_start": True, "speed": 50}, 13),
        ("usvnav/FormationUSV-v0", {"random_start": True, "shield": 2, "viability": 6}, 27),
    ],
)
def test_native_vector_env_steps_like_syncvectorenv_with_random_starts(env_id, kwargs, n_actions):
    n = 6
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.vector.SyncVectorEnv(
        [lambda: gym.make(env_id, disable_env_checker=True, **kwargs) for _ in range(n)],
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    o1, _ = native.reset(seed=7)
    o2, _ = sync.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(120):
        act = rng.integers(0, n_actions, n)
        r1, r2 = native.step(act), sync.step(act)
        for k in range(4):  # obs, reward, terminated, truncated
            np.testing.assert_array_equal(r1[k], r2[k])
        done = r1[2] | r1[3]
        if done.any():
            ended += int(done.sum())
            info1, info2 = r1[4], r2[4]
            np.testing.assert_array_equal(info1["_final_obs"], info2["_final_obs"])
            np.testing.assert_array_equal(info1["final_obs"][done], np.stack(info2["final_obs"][done]))
            assert info1["_final_info"].tolist() == done.tolist()
            assert info1["final_info"]["collision"][done].tolist() == [
                bool(info2["final_info"]["collision"][i]) for i in np.flatnonzero(done)
            ]
    assert ended > n  # the comparison went through auto-resets, and so through random starts


def test_pettingzoo_render_mode_and_actions():
    with pytest.raises(ValueError, match="render_mode"):
        FormationParallelEnv(render_mode="human")
    env = FormationParallelEnv()
    env.reset(seed=0)
    assert env.render_mode is None
    with pytest.raises(ValueError, match="invalid for leader"):
        env.step({"leader": 1.5, "follower_1": 1, "follower_2": 1})
