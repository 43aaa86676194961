"""SAC: a continuous-action learner (PyTorch) beside the DQN agents. Knows arrays and spaces, never maps.

:class:`SACConfig` imports without torch; the agent and its networks load torch when first asked for."""

from __future__ import annotations

from typing import Any

from usvnav.learners.sac.config import SACConfig

__all__ = ["SACAgent", "SACConfig", "squashed_log_prob"]


def __getattr__(name: str) -> Any:
    if name == "SACAgent":
        from usvnav.learners.sac.agent import SACAgent

        return SACAgent
    if name == "squashed_log_prob":
        from usvnav.learners.sac.networks import squashed_log_prob

        return squashed_log_prob
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
