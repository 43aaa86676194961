"""MDPs: kinematics, rewards and the batched cores, with Gymnasium (and PettingZoo) wrappers. Never imports torch."""

from __future__ import annotations

import gymnasium as gym

from usvnav.envs.rewards import SingleRewardConfig
from usvnav.envs.single import SINGLE_ACTIONS_DEG, SingleUSVConfig, SingleUSVCore, StepBatch

SINGLE_ID = "usvnav/SingleUSV-v0"
FORMATION_ID = "usvnav/FormationUSV-v0"


def register_envs() -> None:
    """Register the usvnav environments with Gymnasium (idempotent)."""
    if SINGLE_ID not in gym.registry:
        gym.register(
            id=SINGLE_ID,
            entry_point="usvnav.envs.gym:SingleUSVEnv",
            vector_entry_point="usvnav.envs.gym:SingleUSVVectorEnv",
        )
    if FORMATION_ID not in gym.registry:
        gym.register(
            id=FORMATION_ID,
            entry_point="usvnav.envs.gym:FormationUSVEnv",
            vector_entry_point="usvnav.envs.gym:FormationUSVVectorEnv",
        )


register_envs()

__all__ = [
    "SINGLE_ACTIONS_DEG",
    "FORMATION_ID",
    "SINGLE_ID",
    "SingleRewardConfig",
    "SingleUSVConfig",
    "SingleUSVCore",
    "StepBatch",
    "register_envs",
]
