"""Training that diverges stops with one line and its own exit status, and never writes non-finite weights."""

from __future__ import annotations

import numpy as np
import pytest

from usvnav.cli import EXIT_DIVERGED, main
from usvnav.learners.dqn.agent import DQNAgent
from usvnav.learners.dqn.torch_agent import TorchDQNAgent
from usvnav.training.checkpoint import read_checkpoint
from usvnav.training.config import resolve_config
from usvnav.training.loop import TrainingDiverged, train


def blow_up_after(monkeypatch, cls, n_updates: int) -> None:
    """The agent's weights turn to NaN after ``n_updates`` updates (what a diverging run does)."""
    real, calls = cls.update, {"n": 0}

    def update(self, batch):
        calls["n"] += 1
        loss = real(self, batch)
        if calls["n"] == n_updates:
            nan = {k: np.full_like(v, np.nan) if v.dtype.kind == "f" else v for k, v in self.tensors().items()}
            self.load_tensors(nan)
        return loss

    monkeypatch.setattr(cls, "update", update)


@pytest.mark.parametrize("backend, cls", [("numpy", DQNAgent), ("torch", TorchDQNAgent)])
def test_divergence_is_one_line_and_exit_3(tmp_path, capsys, monkeypatch, backend, cls):
    blow_up_after(monkeypatch, cls, 50)
    argv = ["train", "single", "--scenario", "fig10d", "--backend", backend, "--solved-evals", "0", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "run")]) == EXIT_DIVERGED
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "training diverged at episode" in err[0] and "--lr" in err[0], err


def test_nothing_is_written_after_the_last_good_checkpoint(tmp_path, monkeypatch):
    """Weights that turn non-finite after checkpoints were written: the last checkpoint stays as written, with
    finite weights (the save that would have written NaN refuses)."""
    cfg = resolve_config("single", None, {"map": "simple", "speed": 50.0, "episodes": 100_000, "solved_evals": 0})
    run = tmp_path / "run"
    blow_up_after(monkeypatch, DQNAgent, 3000)
    with pytest.raises(TrainingDiverged, match="nothing written after the last checkpoint \\(episode"):
        train(cfg, run, progress=False, checkpoint_every_s=0.0)
    tensors, meta = read_checkpoint(run)
    assert meta["state"]["episodes"] > 0
    assert all(np.isfinite(t).all() for t in tensors.values() if t.dtype.kind == "f")


def test_rewards_that_would_overflow_float32_are_refused():
    for settings in ({"obstacle": -1e300}, {"terminal": 1e7}):
        with pytest.raises(ValueError, match="within"):
            resolve_config("single", None, settings)
