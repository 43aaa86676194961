"""The shield's action mask through every face of the formation: the batched core's step result, Gymnasium's
``info["action_mask"]`` / ``action_masks()``, the native vector env, PettingZoo, and a real mask-aware learner
(sb3-contrib's MaskablePPO)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import usvnav  # noqa: F401  (registers the ids)
from usvnav.envs import FORMATION_ID, SINGLE_ID
from usvnav.envs.formation import JOINT_TABLE
from usvnav.envs.gym import make_formation_core
from usvnav.envs.pettingzoo import parallel_env


def test_step_batch_carries_the_masks_of_obs_and_final_obs():
    core = make_formation_core(16, map="dense", speed=30.0, shield=3, random_start=True)
    core.reset(seed=3)
    reached = {}
    reset_envs = core.reset_envs

    def remember_then_reset(idx, start=None):  # the poses the step reached, before auto-reset replaces them
        reached.update(x=core.x.copy(), y=core.y.copy(), phi=core.phi.copy())
        reset_envs(idx, start)

    core.reset_envs = remember_then_reset
    rng = np.random.default_rng(0)
    forbidden = ended = 0
    for _ in range(40):
        allowed = np.array([rng.choice(np.flatnonzero(row)) for row in core.mask])
        reached.clear()
        out = core.step(allowed)
        x, y, phi = (reached.get(k, v) for k, v in (("x", core.x), ("y", core.y), ("phi", core.phi)))
        np.testing.assert_array_equal(out.final_mask, core.shield_mask(x, y, phi))  # the reached states'
        np.testing.assert_array_equal(out.mask, core.shield_mask(core.x, core.y, core.phi))  # after auto-reset
        np.testing.assert_array_equal(out.mask, core.mask)
        forbidden += int((~out.mask).sum())
        ended += int((out.terminated | out.truncated).sum())
    assert forbidden > 0 and ended > 0  # the shield does forbid actions on the dense map, and episodes ended


def test_unshielded_envs_allow_everything():
    env = gym.make(SINGLE_ID, map="simple", speed=30)
    _, info = env.reset(seed=0)
    assert info["action_mask"].dtype == np.int8 and info["action_mask"].shape == (13,) and info["action_mask"].all()
    _, _, _, _, info = env.step(6)
    assert info["action_mask"].all()
    core = make_formation_core(4, map="simple")
    core.reset(seed=0)
    assert not core.shielded and core.step(np.full(4, 13)).mask.all()


def test_gymnasium_formation_exposes_the_shield():
    env = gym.make(FORMATION_ID, map="dense", speed=30.0, shield=3)
    unwrapped = env.unwrapped
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["action_mask"], unwrapped.core.mask[0].astype(np.int8))
    for _ in range(30):
        mask = unwrapped.action_masks()
        np.testing.assert_array_equal(mask, info["action_mask"].astype(bool))
        _, _, term, trunc, info = env.step(int(np.flatnonzero(mask)[0]))
        np.testing.assert_array_equal(info["action_mask"], unwrapped.core.mask[0].astype(np.int8))
        if term or trunc:
            break


def test_vector_env_masks():
    venv = gym.make_vec(FORMATION_ID, num_envs=8, vectorization_mode="vector_entry_point", map="dense", shield=2)
    _, info = venv.reset(seed=1)
    assert info["action_mask"].shape == (8, 27)
    for _ in range(25):
        acts = np.array([np.flatnonzero(m)[-1] for m in info["action_mask"]])
        _, _, term, trunc, info = venv.step(acts)
        if (term | trunc).any():
            assert info["final_action_mask"].shape == (8, 27)


def test_pettingzoo_masks_are_the_marginals_of_the_joint_mask():
    env = parallel_env(map="dense", speed=30.0, shield=3)
    _, infos = env.reset(seed=0)
    for _ in range(20):
        joint = infos["leader"]["joint_action_mask"].astype(bool)
        for k, agent in enumerate(env.possible_agents):
            own = np.zeros(3, bool)
            own[JOINT_TABLE[joint, k]] = True
            np.testing.assert_array_equal(infos[agent]["action_mask"].astype(bool), own)
        a = JOINT_TABLE[np.flatnonzero(joint)[0]]
        _, _, terms, truncs, infos = env.step(dict(zip(env.possible_agents, (int(v) for v in a))))
        if any(terms.values()) or any(truncs.values()):
            break


@pytest.mark.slow
def test_maskable_ppo_trains_on_the_shielded_formation():
    sb3_contrib = pytest.importorskip("sb3_contrib")
    import torch

    torch.set_num_threads(1)
    env = gym.make(FORMATION_ID, map="dense", speed=30.0, shield=3, max_episode_steps=60)
    model = sb3_contrib.MaskablePPO("MlpPolicy", env, n_steps=512, batch_size=128, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=2048)
    assert model.num_timesteps >= 2048
    # The learner only ever picks allowed joint actions, deterministic or not.
    obs, _ = env.reset(seed=5)
    for _ in range(30):
        mask = env.unwrapped.action_masks()
        action, _ = model.predict(obs, action_masks=mask, deterministic=False)
        assert mask[int(action)]
        obs, _, term, trunc, _ = env.step(int(action))
        if term or trunc:
            break
