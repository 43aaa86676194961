"""Configs small enough to train in seconds, shared by the tests that train."""

from __future__ import annotations

from concurrent.futures import Future
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file

SMALL = {
    "train_maps": 4,
    "eval_maps": 2,
    "eval_missions": 16,
    "goals_per_map": 2,
    "map_size": 128,
    "mission_px": (30.0, 150.0),
    "num_envs": 16,
    "learning_starts": 200,
    "eval_every": 800,
    "memory": 5_000,
    "batch_size": 32,
    "hidden": (32, 32),
    "n_rays": 13,
}
"""A generalist small enough to train in seconds."""


class InlineExecutor:
    """An executor that runs what it is given at once, on the calling thread: the overlapped schedule of
    ``TrainConfig.overlap`` without the second thread."""

    def submit(self, fn, *args):
        done = Future()
        done.set_result(fn(*args))
        return done

    def shutdown(self, wait=True):
        pass


def assert_overlap_is_timing_free(cfg, runs: Path, monkeypatch, max_env_steps: int) -> dict:
    """Train ``cfg`` (``overlap`` on) with the update thread, then with the same schedule run inline, and check
    the two checkpoints are bit for bit the same; the first's tensors."""
    from usvnav.training.loop import Session, train

    train(cfg, runs / "threads", progress=False, max_env_steps=max_env_steps)
    real_init = Session.__init__

    def inline(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        self._updater.shutdown()
        self._updater = InlineExecutor()

    monkeypatch.setattr(Session, "__init__", inline)
    train(cfg, runs / "inline", progress=False, max_env_steps=max_env_steps)
    a = load_file(str(runs / "threads" / "checkpoint.safetensors"))
    b = load_file(str(runs / "inline" / "checkpoint.safetensors"))
    assert set(a) == set(b) and any(k.startswith("acting.") for k in a)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    return a
