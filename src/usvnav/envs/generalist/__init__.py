"""The goal-conditioned single-USV MDP of the generalist planner: one policy for any map and any mission.

The paper's state is the vessel's own pose on one map, so a trained policy is one memorised route. Here the
observation is what a vessel senses and knows of its mission, in its own frame, with no absolute position:

- ``n_rays`` ranges: the exact range to land
  (:meth:`usvnav.maps.geometry.CollisionRaster.exact_ray_fans`) over a full fan of bearings relative to the
  heading, dead ahead first, divided by ``sensor_range`` (0..1);
- the goal: ``cos``, ``sin`` of its bearing relative to the heading and ``d / (d + sensor_range)`` of its
  distance;
- the previous heading change / 60 deg, and the speed / ``sensor_range``;
- with ``chart=True`` the chart too: ``cos``, ``sin`` of the fast-marching geodesic's descent relative to the
  heading and ``g / (g + sensor_range)`` of the geodesic distance to go.

Vessels on many maps step in one array call: the maps are tiled into one :class:`usvnav.maps.missions.Atlas`
with land between them, so the exact segment test and the rays of one raster serve every map. Each episode
draws a mission from a :class:`usvnav.maps.missions.MissionPool` (a goal with its geodesic field and a start
connected to it through navigable water). The actions and kinematics are the paper's single USV (13 heading
changes of -60..+60 deg, constant speed; :func:`usvnav.sea.kinematics.advance`).

Rewards: ``terminal`` on entering the goal area, ``collision`` on touching land or leaving the map (both end
the episode), ``progress`` per step length gained on the geodesic distance to go (potential-based shaping,
capped at +-2 step lengths), and ``step_cost`` every step.

The package: :mod:`~usvnav.envs.generalist.config` (rewards, sensor fan, settings),
:mod:`~usvnav.envs.generalist.core` (the MDP) and :mod:`~usvnav.envs.generalist.shield` (its shield).
"""

from usvnav.envs.generalist.config import (
    EVAL_MAP_SEED,
    EVAL_POOL_SEED,
    MAX_RAYS,
    PROGRESS_CAP,
    GeneralistConfig,
    GeneralistRewardConfig,
    sensor_bearings,
)
from usvnav.envs.generalist.core import GeneralistCore
from usvnav.envs.generalist.shield import sailable, shield_moves

__all__ = [
    "EVAL_MAP_SEED",
    "EVAL_POOL_SEED",
    "MAX_RAYS",
    "PROGRESS_CAP",
    "GeneralistConfig",
    "GeneralistCore",
    "GeneralistRewardConfig",
    "sailable",
    "sensor_bearings",
    "shield_moves",
]
