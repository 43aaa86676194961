"""Reliability: kill and resume, determinism, and loaders fed garbage."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from safetensors.numpy import load_file

from usvnav.maps import MapError, load_npy, load_png
from usvnav.maps.io import read_sidecar
from usvnav.training.checkpoint import CheckpointError, read_checkpoint
from usvnav.training.config import TrainConfig
from usvnav.training.runs import RunError, load_agent, load_config

TRAIN = ["train", "single", "--scenario", "fig10d", "--seed", "3", "--quiet"]


def cli(*args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "usvnav.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw
    )


def metrics_rows(run: Path) -> list[str]:
    return [ln.rsplit(",", 1)[0] for ln in (run / "metrics.csv").read_text().splitlines()]


@pytest.mark.slow
def test_sigkill_then_resume_continues_and_matches_an_uninterrupted_run(tmp_path):
    killed, clean = tmp_path / "killed", tmp_path / "clean"
    p = cli(*TRAIN, "--out", str(killed), "--checkpoint-every", "0.1")
    deadline = time.time() + 60
    while not (killed / "checkpoint.safetensors").exists() and time.time() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert p.returncode == -signal.SIGKILL, "the run finished before it could be killed"

    # Everything left behind is loadable.
    tensors, meta = read_checkpoint(killed)
    done_at_ckpt = meta["state"]["episodes"]
    assert done_at_ckpt > 0
    load_config(killed)
    load_file(str(killed / "policy.safetensors"))
    json.loads((killed / "policy.json").read_text())

    r = subprocess.run(
        [sys.executable, "-m", "usvnav.cli", "train", "single", "--resume", str(killed), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    rows = metrics_rows(killed)
    episodes = [int(ln.split(",")[0]) for ln in rows[1:]]
    assert episodes == list(range(1, len(episodes) + 1))  # no duplicate, no gap
    assert len(episodes) > done_at_ckpt

    # The same seed without interruption gives the same episodes and bit-identical weights.
    r = subprocess.run(
        [sys.executable, "-m", "usvnav.cli", *TRAIN, "--out", str(clean)], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert metrics_rows(clean) == rows
    a, b = load_file(str(killed / "policy.safetensors")), load_file(str(clean / "policy.safetensors"))
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert (killed / "policy.safetensors").read_bytes() == (clean / "policy.safetensors").read_bytes()


@pytest.mark.slow
@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_writes_a_checkpoint_and_says_how_to_resume(tmp_path, sig, status):
    """Ctrl-C or SIGTERM (a scheduler's stop): a checkpoint, the resume command, and 128 + the signal."""
    run = tmp_path / "run"
    p = cli(*TRAIN, "--out", str(run), "--episodes", "40000", "--solved-evals", "0", "--checkpoint-every", "1000")
    while not (run / "metrics.csv").exists():
        time.sleep(0.02)
    time.sleep(0.5)
    p.send_signal(sig)
    out, err = p.communicate(timeout=60)
    assert p.returncode == status, err
    assert "--resume" in err
    _, meta = read_checkpoint(run)
    assert meta["state"]["episodes"] == len(metrics_rows(run)) - 1


@pytest.mark.slow
def test_resume_with_a_config_that_does_not_match_the_checkpoint(tmp_path):
    run = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "usvnav.cli", *TRAIN, "--episodes", "300", "--out", str(run)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    cfg = json.loads((run / "config.json").read_text())
    cfg["dqn"]["hidden"] = [16, 16]
    cfg["episodes"] = 600
    (run / "config.json").write_text(json.dumps(cfg))
    before = (run / "metrics.csv").read_text()
    r = subprocess.run(
        [sys.executable, "-m", "usvnav.cli", "train", "single", "--resume", str(run)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2 and "does not match" in r.stderr and "Traceback" not in r.stderr
    assert (run / "metrics.csv").read_text() == before  # nothing lost


def test_resume_refuses_changed_settings_and_missing_checkpoint(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "usvnav.cli", "train", "single", "--resume", str(tmp_path), "--speed", "30"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "--speed" in r.stderr
    run = tmp_path / "r"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(TrainConfig().to_json()))
    (run / "metrics.csv").write_text("episode,steps,return,success,collision,wall_s\n")
    r = subprocess.run(
        [sys.executable, "-m", "usvnav.cli", "train", "single", "--resume", str(run)], capture_output=True, text=True
    )
    assert r.returncode == 2 and "no checkpoint" in r.stderr
    assert (run / "config.json").exists() and (run / "metrics.csv").exists()  # nothing lost


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=600))
def test_loaders_fed_random_bytes_fail_cleanly(tmp_path, data):
    for name, loader, err in (
        ("m.png", load_png, MapError),
        ("m.npy", load_npy, MapError),
        ("m.json", read_sidecar, MapError),
    ):
        p = tmp_path / name
        p.write_bytes(data)
        try:
            loader(p)
        except err as exc:
            assert "\n" not in str(exc)
    run = tmp_path / "run"
    run.mkdir(exist_ok=True)
    (run / "checkpoint.safetensors").write_bytes(data)
    with pytest.raises(CheckpointError):
        read_checkpoint(run)
    (run / "config.json").write_bytes(data)
    with pytest.raises(RunError):
        load_config(run)
    (run / "policy.safetensors").write_bytes(data)
    with pytest.raises(RunError):
        load_agent(run, TrainConfig())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.integers(2, 40),
    st.integers(2, 40),
    st.sampled_from(["bool", "uint8", "int64", "float32", "float64"]),
    st.integers(0, 2**31),
)
def test_npy_loader_random_arrays(tmp_path, h, w, dtype, seed):
    rng = np.random.default_rng(seed)
    arr = (rng.random((h, w)) * rng.choice([1, 2, 3])).round().astype(dtype)
    p = tmp_path / "a.npy"
    np.save(p, arr)
    try:
        g = load_npy(p)
    except MapError as exc:
        assert "\n" not in str(exc)
    else:
        np.testing.assert_array_equal(g.occ, arr.astype(bool))
        assert set(np.unique(arr)) <= {0, 1}


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**6), 10**6) | st.floats(allow_nan=True) | st.text(max_size=8),
    lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=8), c, max_size=3),
    max_leaves=8,
)


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(sorted(TrainConfig().to_json()) + ["bogus"]), json_values, max_size=6))
def test_config_accepts_or_names_the_problem(overrides):
    d = TrainConfig().to_json()
    d.update(overrides)
    try:
        TrainConfig.from_json(d)
    except ValueError as exc:
        assert str(exc) and "\n" not in str(exc)


def test_shielded_formation_resume_matches_an_uninterrupted_run(tmp_path):
    # A flexible formation with every stateful aid on (exploring starts redrawn by the viability table, shield
    # masks stored in the replay memory, geodesic progress, 3-step returns with transitions still waiting for
    # their rewards at the stop): stopping and resuming gives bit-identical weights.
    from safetensors.numpy import load_file

    from usvnav.experiments.scenarios import scenario_config
    from usvnav.training.loop import train

    cfg = scenario_config(
        "fig14c", episodes=100_000, learning_starts=200, eval_every=1_000, shield=2, viability=4, n_step=3
    )
    train(cfg, tmp_path / "a", progress=False, max_env_steps=3_200)
    train(cfg, tmp_path / "b", progress=False, max_env_steps=1_600)
    train(cfg, tmp_path / "b", progress=False, max_env_steps=3_200, resume=True)
    a = load_file(str(tmp_path / "a" / "checkpoint.safetensors"))
    b = load_file(str(tmp_path / "b" / "checkpoint.safetensors"))
    assert "replay.next_mask" in a and "replay.nstep_obs" in a
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
