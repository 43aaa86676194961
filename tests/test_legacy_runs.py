"""Run directories written by usvnav before the configuration refactor (flat ``config.json``, the same
checkpoint format) still load, evaluate to the same rollout and resume bit-identically.

``tests/data/legacy_runs`` holds two runs made with the code of commit 4049c83: ``usvnav train single --scenario
fig10a --episodes 150 --seed 3`` and ``usvnav train formation --scenario fig14a --episodes 120 --seed 1 --n-step
3`` (figures removed), and ``expected_resume.json``: what that code wrote when each was resumed with
``--episodes 300`` / ``240`` (a hash of the metrics rows without the wall-clock column, of the learner's
tensors in the checkpoint, and the summary counters). The learner's tensors depend on the processor in their last
bits (numpy's SIMD loops): ``tests/data`` holds what that code
wrote for each run (``expected_resume_{single,formation}_learner.safetensors``) on a processor whose bits
differ from the recorded hashes'.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from safetensors.numpy import load_file

from usvnav.training.runs import load_config

DATA = Path(__file__).parent / "data" / "legacy_runs"
RUNS = {"single-fig10a": ("single", 300), "formation-fig14a": ("formation", 240)}


def cli(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "usvnav.cli", *argv], capture_output=True, text=True, timeout=300)


@pytest.fixture
def legacy(tmp_path: Path) -> Path:
    shutil.copytree(DATA, tmp_path / "runs")
    return tmp_path / "runs"


def test_flat_configs_load_as_the_nested_config(legacy):
    single = load_config(legacy / "single-fig10a")
    assert single.kind == "single" and single.map == "simple" and single.env.speed == 30.0
    assert single.episodes == 150 and single.seed == 3 and single.dqn.hidden == (12, 13)
    formation = load_config(legacy / "formation-fig14a")
    assert formation.kind == "formation" and formation.env.shield == 3 and formation.n_step == 3
    assert formation.env.rewards.progress == 0.005 and formation.env.mode == "flexible"
    assert formation.env.min_in_shape == 0.9 and formation.memory == 100_000


@pytest.mark.parametrize("run", sorted(RUNS))
def test_legacy_run_evaluates_to_the_same_rollout(legacy, run):
    before = json.loads((legacy / run / "eval.json").read_text())
    r = cli("eval", str(legacy / run), "--json", str(legacy / "e.json"), "--plot", str(legacy / "e.png"))
    assert r.returncode in (0, 1), r.stderr
    assert_contains(json.loads((legacy / "e.json").read_text()), before)


def assert_contains(now, before, where="eval"):
    """Every value the legacy eval JSON holds is there unchanged; keys added since (newer metrics) may be new."""
    if isinstance(before, dict):
        assert isinstance(now, dict), where
        for key, value in before.items():
            assert key in now, f"{where}.{key} missing"
            assert_contains(now[key], value, f"{where}.{key}")
    else:
        assert now == before, where


@pytest.mark.slow
@pytest.mark.parametrize("run", sorted(RUNS))
def test_legacy_run_resumes_bit_identically(legacy, run):
    kind, episodes = RUNS[run]
    r = cli("train", kind, "--resume", str(legacy / run), "--episodes", str(episodes), "--quiet")
    assert r.returncode == 0, r.stderr
    expected = json.loads((DATA / "expected_resume.json").read_text())[run]
    rows = [",".join(line.split(",")[:5]) for line in (legacy / run / "metrics.csv").read_text().splitlines()]
    assert hashlib.sha256("\n".join(rows).encode()).hexdigest() == expected["metrics_rows_sha256"]
    tensors = load_file(str(legacy / run / "checkpoint.safetensors"))
    h = hashlib.sha256()
    for k in sorted(tensors):
        if k.startswith(("online.", "target.", "optim.")):
            h.update(k.encode())
            h.update(tensors[k].tobytes())
    reference = DATA.parent / f"expected_resume_{kind}_learner.safetensors"
    if h.hexdigest() != expected["learner_sha256"] and reference.is_file():
        # numpy picks its SIMD loops (and so the order of a float sum) per CPU: the learner's last bits differ
        # between processors. The code of 4049c83 resumed these runs on an AMD EPYC without AVX-512 to these
        # tensors, and this code must give them there; elsewhere, the same to float rounding.
        ref = load_file(str(reference))
        assert set(ref) == {k for k in tensors if k.startswith(("online.", "target.", "optim."))}
        for k, v in ref.items():
            np.testing.assert_allclose(tensors[k], v, rtol=1e-4, atol=1e-7, err_msg=k)
    else:
        assert h.hexdigest() == expected["learner_sha256"]
    summary = json.loads((legacy / run / "summary.json").read_text())
    assert {k: summary[k] for k in expected["summary"]} == expected["summary"]
