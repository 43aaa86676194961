"""The planners, one module each, all on the same maps, starts and goal areas as the RL policies:

* :mod:`~usvnav.planners.rl`: a trained generalist policy (greedy, optionally with a lookahead);
* :mod:`~usvnav.planners.fmm`: fast marching (the geodesic);
* :mod:`~usvnav.planners.astar`: the shortest 8-connected grid path;
* :mod:`~usvnav.planners.apf`: the artificial potential field;
* :mod:`~usvnav.planners.time_optimal`: the fastest route through a current (Zermelo);
* :mod:`~usvnav.planners.follow`: the autopilot that sails a route through the vessel's physics;
* :mod:`~usvnav.planners.formation_search`: a complete search over a shielded formation's joint actions.

The classical planners return a :class:`~usvnav.planners.common.Plan` whose polyline has passed the exact segment
test of :class:`usvnav.maps.geometry.CollisionRaster` (the same test the RL vessels face);
:func:`~usvnav.planners.common.plan_json` gives it the eval-JSON shape.
"""

METHOD_OPTIONS = {
    "rl": ("policy", "lookahead", "speed", "leg_m", "speed_mps", "speed_kn", "step_s", "vessel", "traffic", "domain_m"),
    "fmm": ("speed", "leg_m", "speed_mps", "speed_kn", "step_s", "vessel"),
    "astar": ("speed", "leg_m", "speed_mps", "speed_kn", "step_s", "vessel"),
    "apf": ("speed", "leg_m", "speed_mps", "speed_kn", "step_s", "vessel"),
    "time-optimal": ("current", "wind", "vessel", "depart_h"),
}
"""The planners of :func:`usvnav.plan` and the options each uses besides the mission and the safety margin
(``clearance_m`` / ``clearance_px``, which every planner keeps); any other given is an error."""
METHODS = tuple(METHOD_OPTIONS)
DEFAULT_CLEARANCE_M = 25.0
"""The margin (m) every route keeps from land on a map with a scale when none is given: about two hull lengths of
a harbour workboat, and about the accuracy of the GSHHG coastline behind the harbour presets (tens of metres)."""
DEFAULT_CLEARANCE_PX = 2.0
"""The margin (px) on a map without a scale when none is given."""
LOOKAHEAD = 30
"""Horizon (steps) of the rl planner's lookahead by default (600 px at 20 px a step;
:func:`usvnav.training.rollout.greedy_paths`)."""
