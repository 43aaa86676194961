"""Named hyperparameter sets: the paper's Tables 1, 2 and 4 (usvnav's own defaults are the config dataclasses'
own, :class:`usvnav.training.config.TrainConfig`).

A preset holds settings of :class:`usvnav.training.config.TrainConfig`: ``env`` (the task config's fields), ``dqn``
(:class:`usvnav.learners.dqn.DQNConfig`'s) and the loop's. The paper presets copy the tables and run Algorithm 2
literally: one vessel, one gradient update of 64 transitions per environment step (a replay ratio of 64
sample-gradients per env step).
"""

from __future__ import annotations

import copy
from typing import Any

PAPER_LOOP = {"num_envs": 1, "updates_per_step": 1, "epsilon": 0.1, "learning_starts": 100}
"""Algorithm 2's loop: one vessel, one update per step, fixed epsilon; learning after 100 transitions."""

PRESETS: dict[str, dict[str, Any]] = {
    "table1-30px": {
        "kind": "single",
        "env": {"speed": 30.0},
        "loop": {**PAPER_LOOP, "episodes": 40_000, "memory": 20_000},
        "dqn": {
            "hidden": (12, 13),
            "lr": 0.03,
            "gamma": 0.9,
            "batch_size": 64,
            "target_update": 3000,
            "double_dqn": False,
        },
    },
    "table1-50px": {
        "kind": "single",
        "env": {"speed": 50.0},
        "loop": {**PAPER_LOOP, "episodes": 40_000, "memory": 20_000},
        "dqn": {
            "hidden": (8, 13),
            "lr": 0.007,
            "gamma": 0.9,
            "batch_size": 64,
            "target_update": 3000,
            "double_dqn": False,
        },
    },
    "table2-fixed": {
        "kind": "formation",
        "env": {"speed": 50.0, "mode": "fixed"},
        "loop": {**PAPER_LOOP, "episodes": 100_000, "memory": 200_000},
        "dqn": {
            "hidden": (20, 27),
            "lr": 0.007,
            "gamma": 0.9,
            "batch_size": 64,
            "target_update": 3000,
            "double_dqn": False,
        },
    },
    "table4-flexible": {
        "kind": "formation",
        "env": {"speed": 50.0, "mode": "flexible"},
        "loop": {**PAPER_LOOP, "episodes": 600_000, "memory": 300_000},
        "dqn": {
            "hidden": (20, 27),
            "lr": 0.07,
            "gamma": 0.9,
            "batch_size": 64,
            "target_update": 3000,
            "double_dqn": False,
        },
    },
}


def preset(name: str) -> dict[str, Any]:
    """A copy of the named preset; ValueError naming the known ones otherwise."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; known presets: {', '.join(PRESETS)}")
    return copy.deepcopy(PRESETS[name])


def paper_preset_for(kind: str, speed: float, mode: str = "flexible") -> str:
    """The paper preset of a task: for the single USV by speed (Table 1), for the formation by shape (Tables 2,
    4). The usvnav defaults take its network."""
    if kind == "single":
        return "table1-50px" if speed >= 40 else "table1-30px"
    return "table2-fixed" if mode == "fixed" else "table4-flexible"
