"""The rl planner: a trained generalist's greedy episodes on given missions of a map, all at once (one env each),
with the lookahead of :func:`usvnav.training.rollout.greedy_paths` if asked, in the shape of ``usvnav eval``'s
JSON; and the check that a start can be sailed at all."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from usvnav.envs.core import BatchedCore
from usvnav.evaluation.export import add_lat_lon
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario
from usvnav.training.config import TrainConfig
from usvnav.training.rollout import MissionRollouts, greedy_paths

START_LOOKAHEAD = 12
"""A start pose from which every sequence of this many moves hits land is no mission: the bench redraws it
(:func:`usvnav.experiments.bench.missions`) and ``plan rl`` refuses it (:func:`check_sailable`)."""


def check_sailable(grid: OccupancyGrid, mission: Scenario, speed: float) -> None:
    """A start heading from which every few moves at ``speed`` hit land is bad input (the vessel turns at most
    60 deg a step), not a planning failure: :class:`MapError` saying so."""
    from usvnav.envs.generalist import sailable
    from usvnav.maps.geometry import CollisionRaster

    x, y, phi = (np.array([v], np.float64) for v in mission.start)
    if not sailable(CollisionRaster.build(grid, 0), x, y, phi, np.array([speed]), START_LOOKAHEAD)[0]:
        raise MapError(
            f"start heading {math.degrees(mission.start[2]):.0f} deg faces land: no {START_LOOKAHEAD} moves of "
            f"{speed:g} px (turns of at most 60 deg) stay clear; give another heading or a lower speed"
        )


def plan_missions(
    agent: Any, cfg: TrainConfig, grid: OccupancyGrid, scenarios: list[Scenario], speed: float, lookahead: int = 0
) -> tuple[MissionRollouts, BatchedCore]:
    """A trained generalist's greedy episodes on given missions of one map, all at once (one env each), with a
    ``lookahead`` of that many steps per decision (0: none; see :func:`usvnav.training.rollout.greedy_paths`)."""
    from dataclasses import replace

    from usvnav.envs.generalist import GeneralistConfig, GeneralistCore
    from usvnav.maps.missions import mission_pool

    assert isinstance(cfg.env, GeneralistConfig)
    env = replace(cfg.env, speed=(float(speed), float(speed)))
    core = GeneralistCore([grid], len(scenarios), env, autoreset=False, pool=mission_pool(grid, scenarios))
    start = np.array([sc.start for sc in scenarios], np.float64)
    core.set_missions(np.arange(len(scenarios)), start, np.full(len(scenarios), float(speed)))
    return greedy_paths(core, agent, lookahead), core


def plan_rl_json(
    agent: Any,
    cfg: TrainConfig,
    grid: OccupancyGrid,
    mission: Scenario,
    map_name: str,
    speed: float,
    lookahead: int = 0,
) -> dict[str, Any]:
    """A trained generalist on one mission (``lookahead``: steps simulated ahead per decision, 0: none), in the
    shape of ``usvnav eval``'s JSON (lat/lon on georeferenced maps), with the path's length against the
    fast-marching geodesic and the time per decision."""
    from usvnav.evaluation.metrics import path_metrics
    from usvnav.maps.geodesic import geodesic_field

    ro, core = plan_missions(agent, cfg, grid, [mission], speed, lookahead)
    n = int(ro.steps[0])
    path = ro.paths[: n + 1, 0]
    geo = geodesic_field(grid, mission, 2)[int(mission.start[1]), int(mission.start[0])]
    geodesic = float("nan") if np.ma.is_masked(geo) else float(geo)
    metrics = path_metrics(grid, path)  # the map's raster: the core's is the atlas's, offset
    metrics.update(
        geodesic_px=geodesic,
        ratio_to_geodesic=metrics["path_length_px"] / geodesic if geodesic > 0 else float("nan"),
        decision_s_per_step=ro.decision_s / max(n, 1),
    )
    result = {
        "map": map_name,
        "kind": "plan",
        "method": "rl",
        "lookahead": lookahead,
        "goal": list(mission.goal),
        "goal_half": mission.goal_half,
        "speed": speed,
        "metres_per_px": grid.metres_per_px,
        "success": bool(ro.success[0]),
        "collision": bool(ro.collision[0]),
        "steps": n,
        "vessels": [{"name": "usv", "path": [[float(c) for c in p] for p in path]}],
        "metrics": metrics,
    }
    return add_lat_lon(result, grid)
