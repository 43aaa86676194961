"""Named hyperparameter sets: the paper's Tables 1, 2 and 4, and usvnav's faster defaults.

A preset is a dict of :class:`usvnav.train.TrainConfig` fields (``dqn`` holds :class:`DQNConfig` fields). The
paper presets copy the tables and run Algorithm 2 literally: one vessel, one gradient update of 64 transitions
per environment step (a replay ratio of 64 sample-gradients per env step). The ``usvnav`` defaults keep the
paper's network (chosen by speed), gamma, epsilon, batch and memory, but step 32 vessels in lockstep with 4
updates per vector step (replay ratio 8), use lr 0.01, copy the target network every 500 updates instead of
3000, and use the Double DQN target; ``benchmarks/scenarios.py`` measures the effect (README).
"""

from __future__ import annotations

from typing import Any

PRESETS: dict[str, dict[str, Any]] = {
    "table1-30px": {
        "kind": "single",
        "speed": 30.0,
        "episodes": 40_000,
        "num_envs": 1,
        "updates_per_step": 1,
        "memory": 20_000,
        "epsilon": 0.1,
        "dqn": {"hidden": (12, 13), "lr": 0.03, "gamma": 0.9, "batch_size": 64, "target_update": 3000},
    },
    "table1-50px": {
        "kind": "single",
        "speed": 50.0,
        "episodes": 40_000,
        "num_envs": 1,
        "updates_per_step": 1,
        "memory": 20_000,
        "epsilon": 0.1,
        "dqn": {"hidden": (8, 13), "lr": 0.007, "gamma": 0.9, "batch_size": 64, "target_update": 3000},
    },
    "table2-fixed": {
        "kind": "formation",
        "mode": "fixed",
        "speed": 50.0,
        "episodes": 100_000,
        "num_envs": 1,
        "updates_per_step": 1,
        "memory": 200_000,
        "epsilon": 0.1,
        "dqn": {"hidden": (20, 27), "lr": 0.007, "gamma": 0.9, "batch_size": 64, "target_update": 3000},
    },
    "table4-flexible": {
        "kind": "formation",
        "mode": "flexible",
        "speed": 50.0,
        "episodes": 600_000,
        "num_envs": 1,
        "updates_per_step": 1,
        "memory": 300_000,
        "epsilon": 0.1,
        "dqn": {"hidden": (20, 27), "lr": 0.07, "gamma": 0.9, "batch_size": 64, "target_update": 3000},
    },
}


def preset(name: str) -> dict[str, Any]:
    """A copy of the named preset; ValueError naming the known ones otherwise."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; known presets: {', '.join(PRESETS)}")
    p = dict(PRESETS[name])
    p["dqn"] = dict(p["dqn"])
    return p


def paper_preset_for(kind: str, speed: float, mode: str = "fixed") -> str | None:
    """The paper preset matching a scenario, if any (used to pick network sizes for the defaults)."""
    if kind == "single":
        return "table1-50px" if speed >= 40 else "table1-30px"
    return "table2-fixed" if mode == "fixed" else "table4-flexible"
