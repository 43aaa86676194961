"""The shield for continuous joint actions (``FormationCore.shield_turns``): against brute force, in open water, and
the fixed triangle it keeps for SAC."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from test_formation import GOAL, water
from test_shape_shield import heading_spread, summed_range_error
from usvnav.envs.formation import JOINT_TABLE, VESSEL_ACTIONS_DEG
from usvnav.envs.gym import make_formation_core
from usvnav.maps import load_map
from usvnav.maps.geometry import segment_hits_box
from usvnav.training.config import resolve_config

LATTICE = np.deg2rad(VESSEL_ACTIONS_DEG)


def _reference_turns(core, x, y, phi, proposal, k, shape):
    """Brute force of the continuous shield for one formation: the candidates are the 27 lattice joint actions,
    the proposal and its mean turn for all three; each vessel's first turn is its candidate's, later turns every
    lattice sequence of k - 1 steps; the discrete shield's rules pick the allowed candidates; the proposal if
    allowed, else the allowed candidate nearest to it."""
    cfg, (gx, gy), h = core.config, core.scenario.goal, core.scenario.goal_half
    candidates = [LATTICE[t] for t in JOINT_TABLE] + [proposal, np.full(3, proposal.mean())]

    def safe(v, first):
        for rest in itertools.product(LATTICE, repeat=k - 1):
            px, py, ph, ok = x[v], y[v], phi[v], True
            for turn in (first, *rest):
                ph = ph + turn
                qx, qy = px + cfg.speed * np.cos(ph), py + cfg.speed * np.sin(ph)
                if core.raster.segment_blocked(np.array([px]), np.array([py]), np.array([qx]), np.array([qy]))[0]:
                    ok = False
                    break
                if v == 0 and segment_hits_box(np.array(px), np.array(py), np.array(qx), np.array(qy), gx, gy, h):
                    break
                px, py = qx, qy
            if ok:
                return True
        return False

    n_safe, finishes, after, spread = [], [], [], []
    for turns in candidates:
        ph = phi + turns
        nx, ny = x + cfg.speed * np.cos(ph), y + cfg.speed * np.sin(ph)
        apart = all(np.hypot(nx[i] - nx[m], ny[i] - ny[m]) >= cfg.min_separation for i, m in ((0, 1), (0, 2), (1, 2)))
        n_safe.append(3 * apart + sum(safe(v, turns[v]) for v in range(3)))
        clear = not core.raster.segment_blocked(x, y, nx, ny).any()
        arrives = segment_hits_box(np.array(x[0]), np.array(y[0]), np.array(nx[0]), np.array(ny[0]), gx, gy, h)
        finishes.append(bool(apart and clear and arrives))
        after.append(summed_range_error(core, nx, ny))
        spread.append(heading_spread(ph))
    n_safe, after, spread = np.array(n_safe), np.array(after), np.array(spread)
    allowed = (n_safe == n_safe.max()) | np.array(finishes)
    if shape != "off":  # the formation is in the open here (not in the narrows): the shape shield applies
        now = summed_range_error(core, x, y)
        kept = allowed & (after <= max(after[allowed].min(), now - cfg.shape_reform_px) + 1e-9)
        if shape == "rigid" and now == 0:
            steady = kept & (spread <= heading_spread(phi) + 1e-9)
            kept = steady if steady.any() else kept
        allowed = kept
    if allowed[27]:
        return proposal
    gap = np.where(allowed, [np.square(c - proposal).sum() for c in candidates], np.inf)
    return candidates[int(np.argmin(gap))]


@pytest.mark.parametrize(("k", "shape"), [(1, "off"), (2, "off"), (2, "rigid")])
def test_continuous_shield_matches_brute_force(k, shape):
    # Formations near the walls of the complex map (exploring starts, perturbed: in and out of shape) and
    # proposals of every kind: uniform turns, lattice joint actions, the same turn for all three.
    core = make_formation_core(24, map="complex", speed=30.0, random_start=True)
    core.rng = np.random.default_rng(k)
    core.reset_envs(np.arange(24))
    shielded = make_formation_core(24, map="complex", speed=30.0, autoreset=False, shield=k, shape_shield=shape,
                                   shape_shield_narrows=True)  # fmt: skip
    rng = np.random.default_rng(5)
    spread = rng.choice([2.0, 20.0], size=(24, 1))
    x = core.x + rng.uniform(-1, 1, core.x.shape) * spread
    y = core.y + rng.uniform(-1, 1, core.y.shape) * spread
    on_water = ~shielded.raster.point_blocked(x, y).any(axis=1)
    limit = np.deg2rad(10.0)
    proposals = rng.uniform(-limit, limit, (24, 3))
    proposals[::3] = LATTICE[JOINT_TABLE[rng.integers(0, 27, 8)]]
    proposals[1::6] = proposals[1::6, :1]
    shielded.x, shielded.y, shielded.phi = x, y, core.phi.copy()
    got = shielded.shield_turns(proposals)
    replaced = 0
    for i in np.flatnonzero(on_water):
        want = _reference_turns(shielded, x[i], y[i], core.phi[i], proposals[i], k, shape)
        np.testing.assert_allclose(got[i], want, atol=1e-12)
        replaced += not np.allclose(want, proposals[i])
    assert on_water.sum() >= 12 and 0 < replaced < on_water.sum()  # both outcomes are in the sample


def test_in_open_water_without_a_shape_shield_every_proposal_passes():
    core = make_formation_core(16, map=water(), start=(100.0, 150.0, 0.0), goal=GOAL, speed=30.0, shield=3)
    proposals = np.random.default_rng(0).uniform(-1, 1, (16, 3)) * np.deg2rad(10.0)
    np.testing.assert_array_equal(core.shield_turns(proposals), proposals)
    unshielded = make_formation_core(16, map="complex", speed=30.0)
    np.testing.assert_array_equal(unshielded.shield_turns(proposals), proposals)


def test_sacs_fixed_formation_translates_its_triangle_exactly():
    # SAC's defaults for the fixed shape (the rigid shape shield): whatever three turns the learner asks, the
    # three vessels make the same one (their mean, where it is safe), so headings stay equal, the pair distances
    # stay the start triangle's and the paper's action penalty never applies.
    cfg = resolve_config("formation", settings={"mode": "fixed", "map": "simple", "speed": 30.0, "algo": "sac"})
    assert cfg.env.shape_shield == "rigid" and cfg.env.shield == 1
    core = cfg.make_core(load_map("simple"), 16)
    core.reset(seed=0)
    d0 = np.hypot(core.x[:, [0, 0, 1]] - core.x[:, [1, 2, 2]], core.y[:, [0, 0, 1]] - core.y[:, [1, 2, 2]])
    rng = np.random.default_rng(3)
    live, checked = np.ones(16, bool), 0
    for _ in range(12):
        u = rng.uniform(-1, 1, (16, 3))
        made = core.shield_turns(u * np.deg2rad(10.0))
        step = core.step_continuous(u)
        assert (np.ptp(made, axis=1)[live] < 1e-12).all()
        assert (step.terms["action"][live] == 0.0).all()
        live &= ~(step.terminated | step.truncated)
        d = np.hypot(core.x[:, [0, 0, 1]] - core.x[:, [1, 2, 2]], core.y[:, [0, 0, 1]] - core.y[:, [1, 2, 2]])
        np.testing.assert_allclose(d[live], d0[live], atol=1e-9)
        checked += live.sum()
    assert checked >= 48


def test_sac_trains_the_shielded_flexible_formation_resumes_bit_identically_and_evaluates(tmp_path):
    # The shield between SAC and the core inside the training loop: a short run, stopped and resumed, ends with
    # the same checkpoint as one run through; `usvnav eval` then rolls the policy out under the same shield.
    import json

    from safetensors.numpy import load_file

    from cli_helpers import run_cli
    from usvnav.experiments.scenarios import scenario_config
    from usvnav.training.loop import train

    cfg = scenario_config("fig14a", algo="sac", learning_starts=300, eval_every=1_000, solved_evals=0, population=1)
    assert cfg.env.shield == 3 and cfg.env.shape_shield == "rigid" and cfg.env.viability == 25
    train(cfg, tmp_path / "a", progress=False, max_env_steps=1_920)
    train(cfg, tmp_path / "b", progress=False, max_env_steps=960)
    train(cfg, tmp_path / "b", progress=False, max_env_steps=1_920, resume=True)
    a = load_file(str(tmp_path / "a" / "checkpoint.safetensors"))
    b = load_file(str(tmp_path / "b" / "checkpoint.safetensors"))
    assert a.keys() == b.keys() and a["replay.action"].shape[1] == 3
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    r = run_cli("eval", str(tmp_path / "a"))
    assert r.returncode in (0, 1), r.stderr  # 1: the rollout does not solve (2000 env steps teach little)
    result = json.loads((tmp_path / "a" / "eval.json").read_text())
    assert (r.returncode == 0) == result["metrics"]["solved"]
    assert 0 < result["metrics"]["max_turn_deg"] <= 10.0 + 1e-9
