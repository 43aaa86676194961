"""Memory is bounded before it is used: a run is estimated against its --memory-budget before any big array."""

from __future__ import annotations

import pytest

from cli_helpers import run_cli
from usvnav.training.config import resolve_config


@pytest.mark.parametrize(
    "flags, part",
    [
        (["--hidden", "100000000", "100000000"], "networks"),
        (["--memory", "100000000000"], "replay"),
        (["--envs", "10000000000"], "envs"),
        (["--memory-budget", "0.001"], "maps"),
    ],
)
def test_a_run_over_its_budget_is_refused_with_the_estimate(tmp_path, flags, part):
    out = tmp_path / "run"
    r = run_cli("train", "single", "--scenario", "fig10d", *flags, "--out", str(out))
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "would need about" in lines[0] and f"{part} " in lines[0] and "--memory-budget" in lines[0]
    assert not out.exists()


def test_the_estimate_counts_what_the_run_allocates():
    """Hand-computed: the single USV (obs 3, hidden 8 x 13, 13 actions; the estimate takes the 27 actions of the
    largest task), 20,000 transitions, a 500 x 500 map."""
    cfg = resolve_config("single", None, {"map": "complex", "memory": 20_000, "num_envs": 32})
    est = cfg.memory_estimate(500 * 500)
    per_transition = 2 * 3 * 4 + 32 + 2 * 27
    assert est["replay"] == (20_000 + 32 * 1) * per_transition
    assert est["maps"] == 500 * 500 * (48 + 8)
    assert cfg.dqn.hidden == (8, 13) and cfg.dqn.batch_size == 64
    params = (3 + 1) * 8 + (8 + 1) * 13 + (13 + 1) * 27
    assert est["networks"] == params * 4 * 5 + 64 * 4 * (3 + 8 + 13 + 27) * 6
    generalist = resolve_config("generalist").memory_estimate(0)
    assert 0.5e9 < sum(generalist.values()) < 4e9  # 208 maps of 256 px with 4 goal fields each, 200k replay
