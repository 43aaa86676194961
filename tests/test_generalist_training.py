"""The generalist end to end: the torch learner, resumable training, the held-out evaluation, plan rl, bench."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from safetensors.numpy import load_file

from training_helpers import SMALL
from usvnav.envs.generalist import sailable
from usvnav.experiments.bench import START_LOOKAHEAD, missions
from usvnav.learners.dqn import Batch, DQNConfig, make_agent
from usvnav.maps import named_map
from usvnav.maps.geometry import CollisionRaster
from usvnav.training.config import resolve_config
from usvnav.training.loop import train


def cli(*argv):
    return subprocess.run([sys.executable, "-m", "usvnav.cli", *argv], capture_output=True, text=True, timeout=300)


def test_torch_agent_learns_a_bandit_and_round_trips_its_state():
    cfg = DQNConfig(hidden=(16, 16), lr=1e-2, gamma=0.0, batch_size=64, target_update=10, backend="torch",
                    dueling=True, optimizer="adam", loss="mse")  # fmt: skip
    agent = make_agent(3, 4, cfg, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for _ in range(300):  # reward = 1 for action 2 only, whatever the state; gamma 0: Q(s, a) -> r(a)
        obs = rng.random((64, 3), dtype=np.float32)
        act = rng.integers(0, 4, 64)
        rew = (act == 2).astype(np.float32)
        agent.update(Batch(obs, act, rew, obs, np.ones(64, np.float32)))
    q = agent.q_values(rng.random((8, 3), dtype=np.float32))
    assert (q.argmax(axis=1) == 2).all() and np.allclose(q[:, 2], 1.0, atol=0.15)
    twin = make_agent(3, 4, cfg, np.random.default_rng(9))
    twin.load_tensors(agent.tensors())
    batch = Batch(obs, act, rew, obs, np.ones(64, np.float32))
    agent.update(batch), twin.update(batch)  # the restored optimiser takes the same step
    for k, v in agent.tensors().items():
        np.testing.assert_array_equal(v, twin.tensors()[k], err_msg=k)


def test_generalist_training_resumes_bit_identically(tmp_path):
    cfg = resolve_config("generalist", None, SMALL)
    train(cfg, tmp_path / "a", progress=False, max_env_steps=2_400)
    train(cfg, tmp_path / "b", progress=False, max_env_steps=1_200)
    train(cfg, tmp_path / "b", progress=False, max_env_steps=2_400, resume=True)
    a = load_file(str(tmp_path / "a" / "checkpoint.safetensors"))
    b = load_file(str(tmp_path / "b" / "checkpoint.safetensors"))
    assert set(a) == set(b) and "env.entry" in a and "replay.nstep_obs" in a
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["evals"] and 0.0 <= summary["evals"][-1]["success"] <= 1.0


@pytest.mark.slow
def test_train_generalist_then_plan_and_bench_from_the_command_line(tmp_path):
    run = tmp_path / "g"
    flags = [f"--{k.replace('_', '-')}" for k in ("train_maps", "eval_maps", "eval_missions", "map_size")]
    argv = ["train", "generalist", "--out", str(run), "--steps", "3000", "--quiet", "--envs", "16"]
    argv += [flags[0], "4", flags[1], "2", flags[2], "16", flags[3], "128", "--hidden", "32", "32"]
    argv += ["--learning-starts", "200", "--batch-size", "32", "--memory", "5000", "--n-rays", "13"]
    r = cli(*argv)
    assert r.returncode == 0, r.stderr
    ev = json.loads((run / "eval.json").read_text())
    assert ev["kind"] == "generalist" and ev["missions"] == 16
    r = cli("plan", "rl", "--policy", str(run), "--map", "simple", "--start", "40", "460", "-45", "--goal", "460", "40",
            "--json", str(tmp_path / "p.json"), "--speed", "30")  # fmt: skip
    assert r.returncode in (0, 1), r.stderr
    p = json.loads((tmp_path / "p.json").read_text())
    assert p["vessels"][0]["path"][0][:2] == [40.0, 460.0] and len(p["vessels"][0]["path"]) == p["steps"] + 1
    r = cli("bench", "paper", "--n", "10", "--methods", "rl,fmm", "--policy", str(run), "--out", str(tmp_path / "b"))
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "b" / "results.json").read_text())
    assert {m["method"] for m in res["missions"]} == {"rl", "fmm"} and len(res["missions"]) == 20
    assert sum(res["per_map"][name]["fmm"]["missions"] for name in res["per_map"]) == 10
    assert "Arrived per map" in (tmp_path / "b" / "RESULTS.md").read_text()


def test_plan_rl_bad_inputs_are_one_line_and_exit_2(tmp_path):
    (tmp_path / "notarun").mkdir()
    cases = [
        (["--policy", str(tmp_path / "notarun"), "--map", "simple"], "not a usvnav run directory"),
        (["--policy", str(tmp_path), "--map", "simple", "--start", "250", "250", "0", "--goal", "460", "40"], "land"),
        (["--policy", str(tmp_path), "--map", "simple", "--start", "-5", "460", "0", "--goal", "460", "40"], "off"),
        (["--policy", str(tmp_path), "--map", "simple", "--start", "40", "460", "0"], "both --start"),
        (["--map", "simple", "--start", "4", "460", "180", "--goal", "460", "40"], "faces land"),
        (["--map", "simple", "--start-geo", "50", "-1", "0", "--goal-geo", "50", "-1"], "no georeference"),
        (["--map", "plymouth", "--start-geo", "50.35103", "-4.18529", "0", "--goal-geo", "50.35", "-4.15"], "land"),
    ]
    for extra, expected in cases:
        r = cli("plan", "rl", *extra)
        assert r.returncode == 2 and expected in r.stderr and "Traceback" not in r.stderr, (extra, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1


def test_a_generalist_keeps_its_final_network_not_the_last_that_passed(tmp_path):
    """Every evaluation passes (solve rate 0) but the run never stops early: the policy written is the final
    network (a mission set's success rates differ by noise), while the checkpoint still holds the last passing."""
    cfg = resolve_config("generalist", None, {**SMALL, "solve_rate": 0.0, "solved_evals": 0})
    train(cfg, tmp_path, progress=False, max_env_steps=2_000)
    ckpt = load_file(str(tmp_path / "checkpoint.safetensors"))
    policy = load_file(str(tmp_path / "policy.safetensors"))
    assert any(not np.array_equal(ckpt[f"best.{k}"], v) for k, v in policy.items())  # trained on after it
    for k, v in policy.items():
        np.testing.assert_array_equal(v, ckpt[f"online.{k}"], err_msg=k)


def test_plan_rl_reports_the_clearance_on_the_map_itself():
    """The clearance of a planned path is measured on the map (the core's own raster is an atlas with a margin
    of land around the map, offset from it): brute force over the land squares along the path."""
    from usvnav.planners.rl import plan_rl_json
    from usvnav.training.runs import load_generalist

    grid = named_map("complex")
    agent = load_generalist(None)
    cfg = agent.config
    mission = missions(grid, 1, seed=2, speed=30.0)[0]
    result = plan_rl_json(agent, cfg, grid, mission, "complex", 30.0)
    path = np.array(result["vessels"][0]["path"])[:, :2]
    t = np.linspace(0, 1, 41)[:-1, None]
    pts = np.concatenate([a + (b - a) * t for a, b in zip(path[:-1], path[1:])] + [path[-1:]])
    land = np.argwhere(grid.occ)  # (iy, ix) of the closed unit squares
    dx = np.maximum(np.maximum(land[None, :, 1] - pts[:, :1], pts[:, :1] - land[None, :, 1] - 1), 0)
    dy = np.maximum(np.maximum(land[None, :, 0] - pts[:, 1:], pts[:, 1:] - land[None, :, 0] - 1), 0)
    brute = float(np.hypot(dx, dy).min())
    assert result["success"] and brute > 0.5
    assert abs(result["metrics"]["min_clearance_px"] - brute) < 1.0  # the metric's documented precision


def test_bench_mission_sets_are_reproducible_from_their_seed():
    grid = named_map("complex")
    a, b, c = (missions(grid, 12, seed=s, speed=20.0) for s in (3, 3, 4))
    assert a == b and a != c
    assert all(not grid.occ[int(s.start[1]), int(s.start[0])] for s in a)
    raster = CollisionRaster.build(grid, 0)
    x, y, phi = np.array([s.start for s in a]).T
    assert sailable(raster, x, y, phi, np.full(12, 20.0), START_LOOKAHEAD).all()  # every start can sail off


def test_generalist_settings_are_flags():
    out = cli("train", "generalist", "--help").stdout
    for flag in ("--n-rays", "--sensor-range", "--chart", "--speed", "--steps", "--device", "--dueling"):
        assert flag in out, flag
    assert "--scenario" not in out
    cfg = resolve_config("generalist")
    assert cfg.dqn.backend == "torch" and replace(cfg, seed=3).kind == "generalist"


def test_a_device_that_is_not_there_is_one_line_and_exit_2(tmp_path):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    for device, needle in (("cuda", "no CUDA device"), ("warp-drive", "not a torch device")):
        r = cli("train", "generalist", "--out", str(tmp_path / device), "--device", device, "--steps", "100")
        assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr
        assert not (tmp_path / device).exists()  # nothing written


def test_shipped_policy_plans_a_harbour_mission_given_in_lat_lon(tmp_path):
    out = tmp_path / "p.json"
    r = cli("plan", "rl", "--map", "plymouth", "--leg-m", "260", "--start-geo", "50.31802", "-4.14896", "0",
            "--goal-geo", "50.35074", "-4.14974", "--json", str(out))  # fmt: skip
    assert r.returncode in (0, 1), r.stderr
    result = json.loads(out.read_text())
    lat, lon = result["vessels"][0]["lat_lon"][0]
    assert (lat, lon) == pytest.approx((50.31802, -4.14896), abs=1e-6)  # the start, back from px to WGS84
    assert result["metrics"]["geodesic_px"] > 0 and result["vessels"][0]["length_m"] > 0


def test_bench_success_intervals_are_wilson_score_intervals():
    """Hand-computed: 38 of 40, p = 0.95, z = 1.96: centre (p + z^2 / 2n) / (1 + z^2 / n) = 0.9106, half-width
    z sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n) = 0.0756."""
    from usvnav.stats import wilson_interval

    low, high = wilson_interval(38, 40)
    assert low == pytest.approx(0.9106 - 0.0756, abs=5e-4) and high == pytest.approx(0.9106 + 0.0756, abs=5e-4)
    assert wilson_interval(40, 40)[1] == 1.0 and wilson_interval(0, 10)[0] == 0.0
