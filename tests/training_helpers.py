"""Configs small enough to train in seconds, shared by the tests that train."""

from __future__ import annotations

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
