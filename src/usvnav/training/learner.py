"""The learner of a run, by its ``algo``: the DQN agents (:mod:`usvnav.learners.dqn`) or SAC
(:mod:`usvnav.learners.sac`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from usvnav.envs import ACTION_DIMS
from usvnav.learners.dqn import make_agent
from usvnav.training.config import TrainConfig


def make_learner(cfg: TrainConfig, obs_dim: int, n_actions: int, rng: np.random.Generator, device: str) -> Any:
    """A fresh agent for run ``cfg``: SAC over the task's continuous action, else the DQN of ``cfg.dqn`` over
    ``n_actions`` discrete ones."""
    if cfg.algo == "sac":
        from usvnav.learners.sac import SACAgent

        return SACAgent(obs_dim, ACTION_DIMS[cfg.kind], cfg.sac, rng, device)
    return make_agent(obs_dim, n_actions, cfg.dqn, rng, device)
