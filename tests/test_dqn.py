"""DQN maths: TD targets, target sync, replay, gradients and RMSProp against PyTorch, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from usvnav.learners.dqn import MLP, Batch, DQNAgent, DQNConfig, ReplayMemory, td_target, to_torch


def test_td_target_terminal_and_truncated_hand_computed():
    reward = np.array([1.0, -2.0, 0.5], np.float32)
    terminated = np.array([1.0, 0.0, 0.0], np.float32)  # row 1 is a truncated (time-limit) step: not terminal
    next_q = np.array([[5.0, 7.0], [3.0, -1.0], [0.0, 2.0]], np.float32)
    y = td_target(reward, terminated, 0.9, next_q)
    np.testing.assert_allclose(y, [1.0, 0.7, 2.3], rtol=1e-6)  # 1; -2 + 0.9 * 3; 0.5 + 0.9 * 2


def test_double_dqn_target_uses_online_argmax():
    reward = np.zeros(2, np.float32)
    terminated = np.zeros(2, np.float32)
    next_q_target = np.array([[1.0, 10.0], [4.0, 2.0]], np.float32)
    next_q_online = np.array([[3.0, 0.0], [0.0, 1.0]], np.float32)  # picks a' = 0 and 1
    y = td_target(reward, terminated, 0.5, next_q_target, next_q_online)
    np.testing.assert_allclose(y, [0.5 * 1.0, 0.5 * 2.0])


def random_batch(rng, n=64, d=3, k=13):
    return Batch(
        rng.random((n, d), dtype=np.float32),
        rng.integers(0, k, n),
        (rng.normal(size=n) * 5).astype(np.float32),
        rng.random((n, d), dtype=np.float32),
        (rng.random(n) < 0.2).astype(np.float32),
    )


@pytest.mark.parametrize("loss", ["mse", "huber"])
@pytest.mark.parametrize("clip", [None, 0.5])
def test_update_matches_torch_autograd_and_rmsprop(loss, clip):
    rng = np.random.default_rng(0)
    agent = DQNAgent(3, 13, DQNConfig(hidden=(12, 13), lr=0.01, loss=loss, max_grad_norm=clip, double_dqn=False), rng)
    net, tgt = to_torch(agent.online), to_torch(agent.target)
    opt = torch.optim.RMSprop(net.parameters(), lr=0.01, alpha=0.99, eps=1e-8)
    for _ in range(15):
        b = random_batch(rng)
        our_loss = agent.update(b)
        with torch.no_grad():
            y = (
                torch.from_numpy(b.reward)
                + 0.9 * (1 - torch.from_numpy(b.terminated)) * tgt(torch.from_numpy(b.next_obs)).max(1).values
            )
        q = net(torch.from_numpy(b.obs)).gather(1, torch.from_numpy(b.action)[:, None]).squeeze(1)
        ref = ((q - y) ** 2).mean() if loss == "mse" else torch.nn.functional.smooth_l1_loss(q, y)
        opt.zero_grad()
        ref.backward()
        if clip:
            torch.nn.utils.clip_grad_norm_(net.parameters(), clip)
        opt.step()
        assert our_loss == pytest.approx(ref.item(), rel=1e-4, abs=1e-6)
    ours = agent.online.state_dict()
    for k, v in net.state_dict().items():
        np.testing.assert_allclose(ours[k], v.numpy(), atol=2e-6)


def test_factored_head_matches_torch_autograd():
    # Q(s, a) = Q_0(s, a_0) + Q_1(s, a_1) + Q_2(s, a_2) with a = 9 a_0 + 3 a_1 + a_2: 9 outputs, 27 joint actions,
    # the Double-DQN target taken over the joint sums.
    rng = np.random.default_rng(2)
    agent = DQNAgent(9, 27, DQNConfig(hidden=(16, 16), lr=0.01, factored=3, double_dqn=True), rng)
    assert agent.online.sizes[-1] == 9
    net, tgt = to_torch(agent.online), to_torch(agent.target)
    opt = torch.optim.RMSprop(net.parameters(), lr=0.01, alpha=0.99, eps=1e-8)

    def joint(out):
        return (out[:, 0:3, None, None] + out[:, None, 3:6, None] + out[:, None, None, 6:9]).reshape(-1, 27)

    for _ in range(10):
        b = random_batch(rng, d=9, k=27)
        our_loss = agent.update(b)
        with torch.no_grad():
            nxt = torch.from_numpy(b.next_obs)
            a_star = joint(net(nxt)).argmax(1, keepdim=True)
            y = torch.from_numpy(b.reward) + 0.9 * (1 - torch.from_numpy(b.terminated)) * joint(tgt(nxt)).gather(
                1, a_star
            ).squeeze(1)
        q = joint(net(torch.from_numpy(b.obs))).gather(1, torch.from_numpy(b.action)[:, None]).squeeze(1)
        ref = ((q - y) ** 2).mean()
        opt.zero_grad()
        ref.backward()
        opt.step()
        assert our_loss == pytest.approx(ref.item(), rel=1e-4, abs=1e-6)
    ours = agent.online.state_dict()
    for k, v in net.state_dict().items():
        np.testing.assert_allclose(ours[k], v.numpy(), atol=2e-6)
    obs = rng.random((5, 9), dtype=np.float32)
    q = joint(net(torch.from_numpy(obs))).detach().numpy()
    np.testing.assert_allclose(agent.q_values(obs), q, atol=1e-5)
    np.testing.assert_array_equal(agent.greedy(obs), q.argmax(1))
    with pytest.raises(ValueError, match="equal per-vessel"):
        DQNAgent(9, 26, DQNConfig(factored=3), rng)


def test_target_network_syncs_every_c_updates():
    rng = np.random.default_rng(1)
    agent = DQNAgent(3, 13, DQNConfig(target_update=3, lr=0.05), rng)
    before = agent.target.flat.copy()
    for i in range(1, 7):
        agent.update(random_batch(rng))
        if i % 3:
            np.testing.assert_array_equal(agent.target.flat, before)
            assert not np.array_equal(agent.online.flat, agent.target.flat)
        else:
            np.testing.assert_array_equal(agent.target.flat, agent.online.flat)
            before = agent.target.flat.copy()


def test_replay_ring_buffer_wraps_and_samples_uniformly():
    mem = ReplayMemory(5, 1)
    for k in range(3):
        n = 3
        vals = np.arange(k * n, k * n + n, dtype=np.float32)
        mem.add(vals[:, None], vals.astype(np.int64), vals, vals[:, None] + 100, vals > 7)
    assert mem.size == 5
    # 9 transitions written into 5 slots: 4..8 remain.
    assert sorted(mem.action.tolist()) == [4, 5, 6, 7, 8]
    b = mem.sample(20000, np.random.default_rng(0))
    np.testing.assert_array_equal(b.next_obs[:, 0], b.obs[:, 0] + 100)  # rows stay aligned
    np.testing.assert_array_equal(b.terminated, (b.action > 7).astype(np.float32))
    counts = np.bincount(b.action, minlength=9)[4:]
    assert counts.min() > 3600 and counts.max() < 4400
    with pytest.raises(ValueError):
        ReplayMemory(0, 3)


def test_epsilon_greedy_rates():
    rng = np.random.default_rng(2)
    agent = DQNAgent(3, 13, DQNConfig(), rng)
    obs = np.tile(np.array([[0.3, 0.6, 0.1]], np.float32), (20000, 1))
    greedy = agent.greedy(obs[:1])[0]
    acts = agent.act(obs, 0.1, rng)
    frac_other = np.mean(acts != greedy)
    assert frac_other == pytest.approx(0.1 * 12 / 13, abs=0.01)
    assert np.all(agent.act(obs[:100], 0.0, rng) == greedy)


def test_state_dict_round_trip_and_torch_twin():
    rng = np.random.default_rng(3)
    a = MLP((3, 8, 13, 13), rng)
    b = MLP((3, 8, 13, 13))
    b.load_state_dict(a.state_dict())
    x = rng.random((50, 3), dtype=np.float32)
    np.testing.assert_array_equal(a.forward(x), b.forward(x))
    with torch.no_grad():
        np.testing.assert_allclose(to_torch(a)(torch.from_numpy(x)).numpy(), a.forward(x), atol=1e-6)
    snapshot = a.state_dict()
    a.flat += 1.0  # a snapshot is a copy: later updates do not reach it
    np.testing.assert_array_equal(snapshot["0.bias"], b.state_dict()["0.bias"])
    np.testing.assert_array_equal(snapshot["0.weight"], b.state_dict()["0.weight"])
    with pytest.raises(ValueError, match="shape"):
        MLP((3, 12, 13, 13)).load_state_dict(a.state_dict())
    with pytest.raises(ValueError, match="no tensor"):
        MLP((3, 8, 13, 13)).load_state_dict({})


def test_config_validation():
    for bad in (
        {"lr": -1.0},
        {"lr": float("nan")},
        {"gamma": 1.5},
        {"batch_size": 0},
        {"loss": "l3"},
        {"hidden": (0, 3)},
        {"max_grad_norm": -1.0},
    ):
        with pytest.raises(ValueError):
            DQNConfig(**bad)


def test_n_step_memory_hand_computed():
    # Two envs, n = 3, gamma = 0.5. Env 0 runs 4 steps with rewards 1, 2, 3, 4 and is truncated at the 4th;
    # env 1 terminates at its 2nd step (rewards 10, 20) and restarts (reward 5 at steps 3, 4).
    mem = ReplayMemory(100, 1, n_step=3, gamma=0.5, num_envs=2)
    rewards = [(1.0, 10.0), (2.0, 20.0), (3.0, 5.0), (4.0, 5.0)]
    term = [(False, False), (False, True), (False, False), (False, False)]
    trunc = [(False, False), (False, False), (False, False), (True, False)]
    for t in range(4):
        mem.add_step(
            np.array([[t], [10 + t]], np.float32),
            np.array([t, t]),
            np.array(rewards[t]),
            np.array([[t + 1], [10 + t + 1]], np.float32),
            np.array(term[t]),
            np.array(trunc[t]),
        )
    got = {
        (float(o[0]), int(a)): (float(r), float(no[0]), float(d), float(tm))
        for o, a, r, no, d, tm in zip(
            mem.obs[: mem.size],
            mem.action[: mem.size],
            mem.reward[: mem.size],
            mem.next_obs[: mem.size],
            mem.discount[: mem.size],
            mem.terminated[: mem.size],
        )
    }
    # Env 1 terminated after 2 steps: both waiting transitions end there, no bootstrap.
    assert got[(10.0, 0)] == (10 + 0.5 * 20, 12.0, 0.25, 1.0)
    assert got[(11.0, 1)] == (20.0, 12.0, 0.5, 1.0)
    # Env 0 after 3 rewards: the first transition, R = 1 + 0.5 * 2 + 0.25 * 3, bootstraps from s_3 with 0.125.
    assert got[(0.0, 0)] == (2.75, 3.0, 0.125, 0.0)
    # Truncated at step 4: the rest flush with what they have and still bootstrap from the final state.
    assert got[(1.0, 1)] == (2 + 0.5 * 3 + 0.25 * 4, 4.0, 0.125, 0.0)
    assert got[(2.0, 2)] == (3 + 0.5 * 4, 4.0, 0.25, 0.0)
    assert got[(3.0, 3)] == (4.0, 4.0, 0.5, 0.0)
    assert len(got) == 6  # env 1's restarted episode (steps 3, 4) is still waiting
    assert int(mem._p_count[1]) == 2 and int(mem._p_count[0]) == 0
    y = td_target(
        np.array([2.75], np.float32),
        np.array([0.0], np.float32),
        0.9,
        np.array([[4.0]], np.float32),
        discount=np.array([0.125], np.float32),
    )
    assert y[0] == pytest.approx(2.75 + 0.125 * 4.0)  # the stored discount, not gamma, scales the bootstrap
