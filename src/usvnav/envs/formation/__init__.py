"""The batched three-USV formation MDP (paper III-C): N formations x 3 vessels in arrays
(docs/paper/index.md).

Vessel 0 is the leader, 1 follower 1, 2 follower 2; one centralised controller picks a joint action. The physics
(kinematics and the exact segment test) is the single-USV one, applied to all 3N vessels in one call.

Joint actions: ``Discrete(27)``, index ``9 * a_leader + 3 * a_follower1 + a_follower2`` with each ``a`` in
``{0: -10 deg, 1: 0 deg, 2: +10 deg}``. Index 0 turns all three clockwise (to starboard) and index 26 all three
anticlockwise: the paper's Table 3 numbers them from 1, so its "1" is our 0 and its "27" our 26; 13 = all
straight on.

The package: :mod:`~usvnav.envs.formation.config` (joint actions, observation sizes, rewards and settings),
:mod:`~usvnav.envs.formation.core` (the MDP) and :mod:`~usvnav.envs.formation.shield` (its safety and shape
shields).
"""

from usvnav.envs.formation.config import (
    CONTINUOUS_TABLE,
    FORMATION_OBS_DIM,
    JOINT_TABLE,
    N_JOINT,
    POSITION_RULES,
    PROGRESS_STEP_CAP,
    RELATIVE_OBS_DIM,
    SENSOR_ANGLES_DEG,
    SENSOR_OBS_DIM,
    START_HEADING_SPREAD,
    VESSEL_ACTIONS_DEG,
    VESSEL_ACTIONS_RAD,
    VESSEL_NAMES,
    FormationConfig,
    FormationRewardConfig,
    joint_action,
)
from usvnav.envs.formation.core import FormationCore, broken_rules
from usvnav.envs.formation.shield import FormationShield, heading_spread

__all__ = [
    "CONTINUOUS_TABLE",
    "FORMATION_OBS_DIM",
    "JOINT_TABLE",
    "N_JOINT",
    "POSITION_RULES",
    "PROGRESS_STEP_CAP",
    "RELATIVE_OBS_DIM",
    "SENSOR_ANGLES_DEG",
    "SENSOR_OBS_DIM",
    "START_HEADING_SPREAD",
    "VESSEL_ACTIONS_DEG",
    "VESSEL_ACTIONS_RAD",
    "VESSEL_NAMES",
    "FormationConfig",
    "FormationCore",
    "FormationRewardConfig",
    "FormationShield",
    "broken_rules",
    "heading_spread",
    "joint_action",
]
