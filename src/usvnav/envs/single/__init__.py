"""The batched single-USV MDP (paper III-B): N independent vessels advanced in one array step
(docs/paper/index.md).

This is the only implementation of the physics and rewards; the Gymnasium env, its vector env and the trainers
are thin wrappers over :class:`SingleUSVCore`.

The package: :mod:`~usvnav.envs.single.config` (actions, observation sizes, settings) and
:mod:`~usvnav.envs.single.core` (the MDP).
"""

from usvnav.envs.single.config import (
    CHART_OBS_DIM,
    CHART_SCALE_PX,
    CURRENT_OBS_BOUND,
    OBS_DIM,
    SEA_OBS_DIM,
    SINGLE_ACTIONS_DEG,
    SINGLE_ACTIONS_RAD,
    SingleUSVConfig,
)
from usvnav.envs.single.core import SingleUSVCore

__all__ = [
    "CHART_OBS_DIM",
    "CHART_SCALE_PX",
    "CURRENT_OBS_BOUND",
    "OBS_DIM",
    "SEA_OBS_DIM",
    "SINGLE_ACTIONS_DEG",
    "SINGLE_ACTIONS_RAD",
    "SingleUSVConfig",
    "SingleUSVCore",
]
