"""A population's members (``--population K``): where each member's run lives and the config it trains, shared by
the population's trainer and by what checks a population's policy (:mod:`usvnav.training.runs`)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from usvnav.training.config import TrainConfig

__all__ = ["MEMBERS", "member_config", "member_dir", "member_seed"]

MEMBERS = "members"
"""The folder of a population's member runs inside the run directory."""


def member_seed(seed: int, k: int) -> int:
    """Member ``k``'s seed: the run's own for member 0, else one drawn from ``(seed, k)``, so the members of seeds
    0, 1, 2 never coincide (seed + k would make member 1 of seed 0 the member 0 of seed 1)."""
    if k == 0:
        return seed
    return int(np.random.SeedSequence([seed, k]).generate_state(1, np.uint32)[0] >> 1)


def member_config(cfg: TrainConfig, k: int) -> TrainConfig:
    """The ordinary one-learner run that member ``k`` of ``cfg``'s population trains."""
    return replace(cfg, population=1, seed=member_seed(cfg.seed, k))


def member_dir(run: Path, k: int) -> Path:
    return run / MEMBERS / str(k)
