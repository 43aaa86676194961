"""SAC (``--algo sac``): the squashed Gaussian, the target and temperature updates, the action limits, policy files,
resume, and learning to arrive on a small map."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from usvnav.envs.single import SINGLE_ACTIONS_DEG, SingleUSVConfig, SingleUSVCore
from usvnav.learners.common.replay import Batch, ReplayMemory
from usvnav.learners.common.tensors import batch_tensors
from usvnav.learners.sac import SACAgent, SACConfig, squashed_log_prob
from usvnav.learners.sac.gradients import (
    FlatAdam,
    Workspace,
    alpha_gradient,
    flatten_parameters,
    reference_losses,
    sac_gradients,
)
from usvnav.maps import load_map
from usvnav.sea.kinematics import wrap_angle


def _agent(obs_dim: int = 3, action_dim: int = 1, seed: int = 0, **kw: object) -> SACAgent:
    return SACAgent(obs_dim, action_dim, SACConfig(**kw), np.random.default_rng(seed))  # type: ignore[arg-type]


def _batch(rng: np.random.Generator, n: int = 64, obs_dim: int = 3, action_dim: int = 1) -> Batch:
    return Batch(
        rng.random((n, obs_dim), dtype=np.float32),
        rng.uniform(-1, 1, (n, action_dim)).astype(np.float32),
        rng.normal(size=n).astype(np.float32),
        rng.random((n, obs_dim), dtype=np.float32),
        (rng.random(n) < 0.1).astype(np.float32),
    )


# ------------------------------------------------------------------------------ the squashed Gaussian
@pytest.mark.parametrize(("mean", "std"), [(0.0, 1.0), (0.7, 0.3), (-1.5, 2.0), (3.0, 0.5)])
def test_squashed_log_prob_is_the_change_of_variables_density(mean, std):
    # p_a(a) = p_u(atanh a) / (1 - a^2), in float64 by hand, at points of a across (-1, 1) (far into the tails
    # of tanh too, where the naive log(1 - tanh(u)^2) is -inf).
    u = torch.linspace(-9.0, 9.0, 181, dtype=torch.float64)
    a = torch.tanh(u)
    gauss = -0.5 * ((u - mean) / std) ** 2 - math.log(std) - 0.5 * math.log(2 * math.pi)
    by_hand = gauss - torch.log1p(-(a.double() ** 2))
    ours = squashed_log_prob(u[:, None], torch.tensor([[mean]], dtype=torch.float64),
                             torch.tensor([[math.log(std)]], dtype=torch.float64))  # fmt: skip
    finite = torch.isfinite(by_hand)
    assert finite[:100].all()
    torch.testing.assert_close(ours[finite], by_hand[finite], rtol=1e-9, atol=1e-9)
    assert torch.isfinite(ours).all()


@pytest.mark.parametrize(("mean", "std"), [(0.0, 1.0), (0.7, 0.3), (-1.5, 2.0)])
def test_squashed_density_integrates_to_one_and_matches_samples(mean, std):
    # Numerically: the density of a integrates to 1 over (-1, 1), and over each bin of a histogram it gives the
    # share of tanh(Gaussian samples) in that bin. Integrals substitute a = tanh(u), da = du / cosh(u)^2, on a
    # fine grid of u (the density of a piles up at +-1 for a wide Gaussian).
    u = np.linspace(mean - 12 * std, mean + 12 * std, 400_001)
    logp = squashed_log_prob(torch.as_tensor(u)[:, None], torch.tensor([[mean]], dtype=torch.float64),
                             torch.tensor([[math.log(std)]], dtype=torch.float64)).numpy()  # fmt: skip
    integrand = np.exp(logp) / np.cosh(u) ** 2
    assert np.trapezoid(integrand, u) == pytest.approx(1.0, abs=1e-6)
    samples = np.tanh(np.random.default_rng(0).normal(mean, std, 400_000))
    hist, edges = np.histogram(samples, bins=20, range=(-0.95, 0.95))
    a = np.tanh(u)
    expected = np.array([np.trapezoid(integrand[(a >= lo) & (a <= hi)], u[(a >= lo) & (a <= hi)])
                         for lo, hi in zip(edges[:-1], edges[1:])]) * samples.size  # fmt: skip
    big = expected > 2000
    np.testing.assert_allclose(hist[big], expected[big], rtol=0.05)


def test_log_prob_of_a_vector_action_is_the_sum_over_its_dimensions():
    u = torch.tensor([[0.3, -1.2, 2.0]])
    mean, log_std = torch.tensor([[0.1, 0.0, 1.0]]), torch.tensor([[-0.5, 0.2, 0.0]])
    each = [squashed_log_prob(u[:, i : i + 1], mean[:, i : i + 1], log_std[:, i : i + 1]) for i in range(3)]
    torch.testing.assert_close(squashed_log_prob(u, mean, log_std), sum(each))


# ------------------------------------------------------------------------------- the updates
def test_target_critics_follow_by_polyak_averaging():
    agent = _agent(tau=0.05)
    rng = np.random.default_rng(1)
    for _ in range(3):
        agent.update(_batch(rng))
    before = {k: v.clone() for k, v in agent.critic_target.state_dict().items()}
    agent.update(_batch(rng))
    online = agent.critic.state_dict()
    for k, v in agent.critic_target.state_dict().items():
        torch.testing.assert_close(v, 0.95 * before[k] + 0.05 * online[k], rtol=1e-6, atol=1e-7)
        assert not torch.equal(v, online[k])


def test_sync_target_copies_the_critics():
    agent = _agent()
    agent.update(_batch(np.random.default_rng(1)))
    agent.sync_target()
    for k, v in agent.critic_target.state_dict().items():
        assert torch.equal(v, agent.critic.state_dict()[k])


@pytest.mark.parametrize(("entropy", "rises"), [(-3.0, True), (1.0, False)])
def test_temperature_rises_below_the_target_entropy_and_falls_above(entropy, rises):
    # target entropy -1 (minus the action's dimension): a policy whose entropy -log pi is below it needs more
    # exploration, so d loss / d log_alpha < 0 and a gradient step raises alpha; above it, the reverse. The
    # gradient by hand equals autograd's of the loss -mean(log_alpha (log pi + target)).
    agent = _agent()
    assert agent.target_entropy == -1.0
    logp = torch.full((32,), -entropy)
    grad = float(alpha_gradient(logp, agent.target_entropy))
    assert (grad < 0) == rises and grad == pytest.approx(-(-entropy + agent.target_entropy))
    log_alpha = torch.zeros(1, requires_grad=True)
    (-(log_alpha * (logp + agent.target_entropy)).mean()).backward()
    assert grad == pytest.approx(float(log_alpha.grad))
    before = agent.alpha
    agent.optim.grad.zero_()
    agent._grads[2].fill_(grad)
    agent.optim.step()
    assert (agent.alpha > before) == rises


def test_the_temperature_stays_put_without_autotuning():
    agent = _agent(autotune_alpha=False, init_alpha=0.3)
    agent.update(_batch(np.random.default_rng(1)))
    assert agent.alpha == pytest.approx(0.3)


def _autograd_gradients(agent: SACAgent, tensors, noise) -> list[torch.Tensor]:  # type: ignore[no-untyped-def]
    params = [*agent.actor.parameters(), *agent.critic.parameters(), agent.log_alpha]
    for p in params:
        p.grad = None
    losses = reference_losses(agent.networks, agent.log_alpha,
                              agent.target_entropy, tensors, noise)  # fmt: skip
    sum(losses).backward()
    return [p.grad.clone() for p in params]


@pytest.mark.parametrize("action_dim", [1, 3])
def test_hand_derived_gradients_equal_autograds(action_dim):
    # The update's gradients (actor through the frozen smaller critic and the squashed Gaussian's log-probability,
    # both critics against the target, the temperature) against autograd on the textbook losses, after a few
    # updates (so the critics differ from their targets and the ReLUs are mixed), with terminal transitions and
    # the n-step memory's per-transition discount.
    rng = np.random.default_rng(3)
    agent = _agent(obs_dim=5, action_dim=action_dim)
    for _ in range(5):
        agent.update(_batch(rng, 256, 5, action_dim))
    batch = _batch(rng, 256, 5, action_dim)
    tensors = (
        *batch_tensors(batch, agent.device, 0.9)[:5],
        torch.as_tensor(rng.uniform(0.5, 0.9, 256), dtype=torch.float32),
    )
    noise = (torch.randn(256, action_dim), torch.randn(256, action_dim))
    alpha = agent.log_alpha.detach().exp()
    # the agent's workspace, as its updates use it (buffers written by the updates before)
    loss = sac_gradients(agent.networks, alpha, agent.target_entropy, tensors, noise, agent._grads, agent._workspace)
    ours = [g.clone() for g in (*agent._grads[0], *agent._grads[1], agent._grads[2])]
    reference = _autograd_gradients(agent, tensors, noise)
    want = reference_losses(agent.networks, agent.log_alpha, agent.target_entropy, tensors, noise)[0]
    torch.testing.assert_close(loss, want.detach())
    assert len(ours) == len(reference) == 13
    for mine, ref in zip(ours, reference, strict=True):
        assert ref.abs().max() > 0  # every parameter gets a gradient
        torch.testing.assert_close(mine, ref, rtol=1e-4, atol=1e-6 * float(ref.abs().max()))


def test_a_reused_workspace_gives_the_fresh_ones_gradients():
    # The buffers of earlier updates (of other batch sizes too) never leak into a later update's gradients.
    rng = np.random.default_rng(4)
    agent = _agent(obs_dim=5, action_dim=2)
    workspace = Workspace()
    for n in (256, 100, 256, 7):
        batch = _batch(rng, n, 5, 2)
        tensors = batch_tensors(batch, agent.device, 0.9)
        noise = (torch.randn(n, 2), torch.randn(n, 2))
        alpha = agent.log_alpha.detach().exp()
        sac_gradients(agent.networks, alpha, agent.target_entropy, tensors, noise, agent._grads, workspace)
        reused = [g.clone() for g in (*agent._grads[0], *agent._grads[1], agent._grads[2])]
        sac_gradients(agent.networks, alpha, agent.target_entropy, tensors, noise, agent._grads)
        fresh = [g.clone() for g in (*agent._grads[0], *agent._grads[1], agent._grads[2])]
        for a, b in zip(reused, fresh, strict=True):
            assert torch.equal(a, b)
        agent.update(batch)  # the weights move between batch sizes


def test_flat_adam_is_torch_adam():
    # Adam on the flat buffer against torch.optim.Adam on the same parameters and gradients, 20 steps.
    gen = torch.Generator().manual_seed(0)
    params = [torch.nn.Parameter(torch.randn(4, 3, generator=gen)), torch.nn.Parameter(torch.randn(5, generator=gen))]
    twins = [torch.nn.Parameter(p.detach().clone()) for p in params]
    flat, grad, views = flatten_parameters(params)
    ours, theirs = FlatAdam(flat, grad, 1e-2), torch.optim.Adam(twins, lr=1e-2)
    for _ in range(20):
        for v, t in zip(views, twins, strict=True):
            g = torch.randn(v.shape, generator=gen)
            v.copy_(g)
            t.grad = g.clone()
        ours.step()
        theirs.step()
    for p, t in zip(params, twins, strict=True):
        torch.testing.assert_close(p.detach(), t.detach(), rtol=1e-6, atol=1e-7)


def test_critic_and_actor_losses_move_their_own_networks_only():
    # One gradient buffer: the actor's loss must not reach the critics' weights (they read frozen critics), the
    # critics' loss must not reach the actor (their targets are constants). Check by zeroing each term's weight.
    rng = np.random.default_rng(2)
    agent = _agent()
    batch = _batch(rng, 128)
    tensors = batch_tensors(batch, agent.device, 0.9)
    noise = (torch.randn(128, 1), torch.randn(128, 1))
    params = [*agent.actor.parameters(), *agent.critic.parameters(), agent.log_alpha]
    n_actor = len(list(agent.actor.parameters()))
    for keep in ("critic", "actor"):
        for p in params:
            p.grad = None
        c, a, al = reference_losses(agent.networks, agent.log_alpha,
                                    agent.target_entropy, tensors, noise)  # fmt: skip
        (c if keep == "critic" else a).backward()
        moved = [p.grad is not None and bool(p.grad.abs().sum() > 0) for p in params]
        assert moved[:n_actor] == [keep == "actor"] * n_actor
        assert moved[n_actor:-1] == [keep == "critic"] * (len(params) - n_actor - 1)
        assert not moved[-1]


# ----------------------------------------------------------------------------- action limits
@functools.cache
def _open_water_core() -> SingleUSVCore:
    return SingleUSVCore(load_map("empty"), 4, SingleUSVConfig(speed=10.0))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=32), min_size=4, max_size=4))
def test_continuous_actions_never_turn_beyond_the_limit(values):
    core = _open_water_core()
    core.reset(seed=0)
    phi0 = core.phi.copy()
    core.step_continuous(np.array(values, np.float64)[:, None])
    turn = np.degrees(np.abs(wrap_angle(core.phi - phi0)))
    assert (turn <= 60.0 + 1e-9).all()
    expect = np.clip(np.array(values, np.float64), -1, 1) * 60.0
    np.testing.assert_allclose(np.degrees(wrap_angle(core.phi - phi0)), expect, atol=1e-9)


def test_the_policy_acts_within_minus_one_and_one():
    agent = _agent(action_dim=3, obs_dim=9)
    obs = np.random.default_rng(0).normal(scale=100.0, size=(512, 9)).astype(np.float32)
    for a in (agent.act(obs, 0.0, np.random.default_rng(1)), agent.greedy(obs)):
        assert a.shape == (512, 3) and np.abs(a).max() <= 1.0


def test_numpy_acting_is_the_torch_actors_policy_as_the_weights_change():
    # Acting runs in numpy on views of the actor's weights: it must follow the optimiser's in-place updates and a
    # load of other weights, and agree with the torch actor (Actor.sample with the same noise; tanh of the mean).
    rng = np.random.default_rng(2)
    agent, other = _agent(obs_dim=4, action_dim=2), _agent(obs_dim=4, action_dim=2, seed=7)
    obs = rng.normal(size=(32, 4)).astype(np.float32)
    for step in range(3):
        if step == 1:
            for _ in range(3):
                agent.update(_batch(rng, 64, 4, 2))
        if step == 2:
            agent.load_tensors(other.tensors())
        draws = np.random.default_rng(step).standard_normal((32, 2)).astype(np.float32)
        want, _ = agent.actor.sample(torch.as_tensor(obs), torch.as_tensor(draws))
        got = agent.act(obs, 0.0, np.random.default_rng(step))
        np.testing.assert_allclose(got, want.detach().numpy(), atol=1e-6)
        mean, _ = agent.actor(torch.as_tensor(obs))
        np.testing.assert_allclose(agent.greedy(obs), torch.tanh(mean).detach().numpy(), atol=1e-6)
    np.testing.assert_allclose(agent.greedy(obs), other.greedy(obs), atol=0)


def test_a_table_turn_as_a_continuous_action_steps_like_the_discrete_action():
    grid = load_map("complex")
    a = np.arange(13)
    disc, cont = (SingleUSVCore(grid, 13, SingleUSVConfig(speed=30.0)) for _ in range(2))
    disc.reset(seed=0), cont.reset(seed=0)
    out_d = disc.step(a)
    out_c = cont.step_continuous((SINGLE_ACTIONS_DEG[a] / 60.0)[:, None])
    np.testing.assert_allclose(cont.x, disc.x, atol=1e-12)
    np.testing.assert_allclose(cont.phi, disc.phi, atol=1e-12)
    np.testing.assert_allclose(out_c.reward, out_d.reward, atol=1e-12)


@pytest.mark.parametrize("bad", [np.zeros((3, 1)), np.zeros((4, 2)), np.full((4, 1), np.nan)])
def test_continuous_actions_of_the_wrong_shape_or_nan_are_refused(bad):
    core = SingleUSVCore(load_map("empty"), 4, SingleUSVConfig())
    core.reset(seed=0)
    with pytest.raises(ValueError):
        core.step_continuous(bad)


# ------------------------------------------------------------------- files, resume, learning
def test_checkpoint_tensors_round_trip_to_identical_updates():
    rng = np.random.default_rng(3)
    a = _agent(seed=1)
    for _ in range(5):
        a.update(_batch(rng))
    b = _agent(seed=9)
    b.load_tensors(a.tensors())
    batch = _batch(rng)
    assert a.update(batch) == b.update(batch)
    for k, v in a.tensors().items():
        np.testing.assert_array_equal(v, b.tensors()[k], err_msg=k)


def test_replay_memory_keeps_action_vectors_with_n_step_returns():
    m = ReplayMemory(100, 3, n_step=2, gamma=0.5, num_envs=2, action_dim=3)
    obs = np.zeros((2, 3), np.float32)
    m.add_step(obs, np.array([[0.1, 0.2, 0.3], [-1, 0, 1]], np.float32), np.ones(2), obs, np.zeros(2, bool),
               np.zeros(2, bool))  # fmt: skip
    m.add_step(obs, np.zeros((2, 3), np.float32), np.ones(2), obs, np.array([False, True]), np.zeros(2, bool))
    assert m.size == 3
    stored = {tuple(round(v, 3) for v in m.action[i].tolist()): float(m.reward[i]) for i in range(m.size)}
    assert stored[(0.1, 0.2, 0.3)] == 1.5 and stored[(-1.0, 0.0, 1.0)] == 1.5 and stored[(0.0, 0.0, 0.0)] == 1.0


def _sac_config(**kw: object):
    from usvnav.experiments.scenarios import scenario_config

    return scenario_config(
        "fig10a",
        algo="sac",
        **{"episodes": 100_000, "learning_starts": 500, "eval_every": 2_000, "population": 1, **kw},
    )


def test_sac_training_resumes_bit_identically_and_its_policy_reloads(tmp_path):
    from safetensors.numpy import load_file

    from usvnav.training import runs
    from usvnav.training.loop import train

    cfg = _sac_config(solved_evals=0, n_step=2)
    train(cfg, tmp_path / "a", progress=False, max_env_steps=2_560)
    train(cfg, tmp_path / "b", progress=False, max_env_steps=1_280)
    train(cfg, tmp_path / "b", progress=False, max_env_steps=2_560, resume=True)
    a = load_file(str(tmp_path / "a" / "checkpoint.safetensors"))
    b = load_file(str(tmp_path / "b" / "checkpoint.safetensors"))
    assert a.keys() == b.keys() and "critic_target.layers.0.weight" in a and a["replay.action"].ndim == 2
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    # The policy file reloads into an agent that acts exactly as the trained one.
    loaded = runs.load_agent(tmp_path / "a", cfg)
    trained = SACAgent(3, 1, cfg.sac, np.random.default_rng(5))
    trained.load_tensors(a)
    obs = np.random.default_rng(0).random((64, 3), dtype=np.float32)
    np.testing.assert_array_equal(loaded.greedy(obs), trained.greedy(obs))


def test_a_torch_run_sets_torch_to_its_threads_and_numpy_blas_to_one(tmp_path):
    # SAC acts in numpy: BLAS workers would spin on the cores torch's threads (or other runs) compute on; at two
    # torch threads with BLAS on two, SAC ran 3-5 x slower than at one.
    import os
    from dataclasses import replace

    import torch
    from threadpoolctl import threadpool_info

    from usvnav.training.loop import train

    before = torch.get_num_threads()
    try:
        for threads in (1, 2) if (os.cpu_count() or 1) >= 2 else (1,):  # BLAS never takes more than the cores
            train(replace(_sac_config(solved_evals=0), torch_threads=threads), tmp_path / f"t{threads}",
                  progress=False, max_env_steps=64)  # fmt: skip
            assert torch.get_num_threads() == threads
            blas = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
            assert blas and all(n == 1 for n in blas)
    finally:
        torch.set_num_threads(before)


@pytest.mark.slow
def test_sac_learns_to_arrive_from_the_command_line(tmp_path):
    import json

    from cli_helpers import run_cli

    out = tmp_path / "run"
    # one learner (not the default population of four) must learn it
    r = run_cli("train", "single", "--scenario", "fig10a", "--algo", "sac", "--seed", "0", "--steps", "60000",
                "--population", "1", "--out", str(out), "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    result = json.loads((out / "eval.json").read_text())
    assert result["success"] and not result["collision"]
    turns = np.abs(result["metrics"]["heading_changes_deg"])
    assert 0 < turns.max() <= 60.0 and not np.allclose(turns % 10, 0)  # continuous, within the limit
    assert json.loads((out / "policy.json").read_text())["algo"] == "sac"


def test_the_gymnasium_env_with_a_box_action_passes_check_env():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from usvnav.envs import FORMATION_ID, SINGLE_ID

    env = gym.make(SINGLE_ID, map="simple", speed=30.0, continuous=True)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.5], np.float32))
    assert info["reward_terms"]["heading"] < 0
    formation = gym.make(FORMATION_ID, map="simple", continuous=True)
    assert formation.action_space.shape == (3,)
    check_env(formation.unwrapped, skip_render_check=True)
    vec = gym.make_vec(SINGLE_ID, num_envs=4, vectorization_mode="vector_entry_point", map="simple", continuous=True)
    vec.reset(seed=0)
    obs, *_ = vec.step(np.zeros((4, 1), np.float32))
    assert obs.shape == (4, 3)
