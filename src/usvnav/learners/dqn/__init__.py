"""DQN: the Q-network, replay memory and agents (numpy for the paper's MLPs, PyTorch beyond). Knows arrays and
spaces, never maps."""

from __future__ import annotations

from typing import Any

import numpy as np

from usvnav.learners.common.network import MLP, to_torch, torch_q_network
from usvnav.learners.common.replay import Batch, ReplayMemory
from usvnav.learners.dqn.agent import DQNAgent, DQNConfig, td_target


def make_agent(obs_dim: int, n_actions: int, config: DQNConfig, rng: np.random.Generator, device: str = "cpu") -> Any:
    """The learner of ``config.backend``: :class:`DQNAgent` (numpy) or
    :class:`usvnav.learners.dqn.torch_agent.TorchDQNAgent`."""
    if config.backend == "torch":
        from usvnav.learners.dqn.torch_agent import TorchDQNAgent

        return TorchDQNAgent(obs_dim, n_actions, config, rng, device)
    return DQNAgent(obs_dim, n_actions, config, rng)


__all__ = [
    "MLP",
    "Batch",
    "DQNAgent",
    "DQNConfig",
    "ReplayMemory",
    "make_agent",
    "td_target",
    "to_torch",
    "torch_q_network",
]
