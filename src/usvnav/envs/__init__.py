"""MDPs: kinematics, rewards and the batched cores, with Gymnasium (and PettingZoo) wrappers. Never imports torch."""

from __future__ import annotations

import gymnasium as gym

from usvnav.envs.core import BatchedCore, StepBatch
from usvnav.envs.formation import FormationConfig, FormationCore, FormationRewardConfig
from usvnav.envs.generalist import GeneralistConfig, GeneralistCore
from usvnav.envs.rewards import SingleRewardConfig
from usvnav.envs.single import SINGLE_ACTIONS_DEG, SingleUSVConfig, SingleUSVCore
from usvnav.maps.grid import OccupancyGrid, Scenario

SINGLE_ID = "usvnav/SingleUSV-v0"
FORMATION_ID = "usvnav/FormationUSV-v0"

EnvConfig = SingleUSVConfig | FormationConfig | GeneralistConfig
"""The config of one task: what defines it besides the map."""
ENV_CONFIGS: dict[str, type[SingleUSVConfig] | type[FormationConfig] | type[GeneralistConfig]] = {
    "single": SingleUSVConfig,
    "formation": FormationConfig,
    "generalist": GeneralistConfig,
}
"""Task name -> its config class (the ``kind`` of run configs and eval JSON)."""
_CORES: dict[str, type[BatchedCore]] = {
    "single": SingleUSVCore,
    "formation": FormationCore,
    "generalist": GeneralistCore,
}

ACTION_DIMS: dict[str, int] = {kind: core.action_dim for kind, core in _CORES.items()}
"""Task name -> dimensions of its continuous action (0: discrete actions only)."""


def make_core(
    config: EnvConfig,
    grid: OccupancyGrid | None,
    num_envs: int,
    scenario: Scenario | None = None,
    autoreset: bool = True,
    evaluation: bool = False,
) -> BatchedCore:
    """The batched core of the task ``config`` on ``grid`` (the map's own start and goal unless ``scenario``;
    the generalist makes its own maps and missions)."""
    return _CORES[config.kind].build(config, grid, num_envs, scenario, autoreset, evaluation)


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
    "ACTION_DIMS",
    "ENV_CONFIGS",
    "FORMATION_ID",
    "SINGLE_ACTIONS_DEG",
    "SINGLE_ID",
    "BatchedCore",
    "EnvConfig",
    "FormationConfig",
    "FormationCore",
    "FormationRewardConfig",
    "SingleRewardConfig",
    "SingleUSVConfig",
    "SingleUSVCore",
    "StepBatch",
    "make_core",
    "register_envs",
]
