"""SAC: a continuous-action learner (PyTorch) beside the DQN agents. Knows arrays and spaces, never maps."""

from __future__ import annotations

from usvnav.sac.agent import SACAgent, SACConfig
from usvnav.sac.networks import squashed_log_prob

__all__ = ["SACAgent", "SACConfig", "squashed_log_prob"]
