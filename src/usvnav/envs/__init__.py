"""MDPs: kinematics, rewards and the batched cores, with Gymnasium (and PettingZoo) wrappers. Never imports torch."""

from __future__ import annotations

from usvnav.envs.core import BatchedCore, StepBatch
from usvnav.envs.formation import FormationConfig, FormationCore, FormationRewardConfig
from usvnav.envs.generalist import GeneralistConfig, GeneralistCore
from usvnav.envs.rewards import SingleRewardConfig
from usvnav.envs.single import SINGLE_ACTIONS_DEG, SingleUSVConfig, SingleUSVCore
from usvnav.maps.grid import OccupancyGrid, Scenario
from usvnav.registration import FORMATION_ID, GENERALIST_ID, SINGLE_ID, register_envs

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
N_ACTIONS: dict[str, int] = {kind: core.n_actions for kind, core in _CORES.items()}
"""Task name -> its discrete actions (the formation's 27 joint actions)."""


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
    return _CORES[config.kind].from_config(config, grid, num_envs, scenario, autoreset, evaluation)


register_envs()

__all__ = [
    "ACTION_DIMS",
    "ENV_CONFIGS",
    "N_ACTIONS",
    "FORMATION_ID",
    "GENERALIST_ID",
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
