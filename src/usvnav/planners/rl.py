"""The rl planner: a trained generalist's greedy episodes on given missions of a map, all at once (one env each),
with the lookahead of :func:`usvnav.training.rollout.greedy_paths` if asked, in the shape of ``usvnav eval``'s
JSON; and the check that a start can be sailed at all."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from usvnav.envs.core import BatchedCore
from usvnav.evaluation.export import add_lat_lon
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario
from usvnav.planners.rl_traffic import TargetWorld, TrafficAvoidance
from usvnav.traffic.judge import Rules
from usvnav.traffic.targets import Targets
from usvnav.training.config import TrainConfig
from usvnav.training.rollout import MissionRollouts, greedy_paths


@dataclass(frozen=True)
class Traffic:
    """What the rl planner needs to share the water: the targets (px, px/s), the own vessel's speed over the
    ground (px/s: its step in px over this is the time a step takes), the rules in px and s, the lookahead's
    settings."""

    targets: Targets | TargetWorld
    """Given targets, or ones that answer the own vessel (:class:`usvnav.planners.rl_traffic.TargetWorld`)."""
    own_speed_px_s: float
    rules: Rules
    avoidance: TrafficAvoidance = TrafficAvoidance()
    t0_s: float = 0.0
    """The time the mission starts at (s from departure: after a leg out of the safety margin)."""


TRAFFIC_HORIZON = 2.0
"""Targets must stay on water for this many times the straight passage at the own speed (the time a plan can
take and be judged over)."""


def traffic_for(
    grid: OccupancyGrid, mission: Scenario, margin: Any, targets: Targets, rules_m: Rules, speed_mps: float
) -> Traffic:
    """The rl planner's :class:`Traffic` of a mission (``margin``: its
    :class:`usvnav.planners.clearance.MarginMission` or None), the targets checked to stay on water
    (:func:`usvnav.traffic.files.check_on_water`)."""
    from usvnav.traffic.files import check_on_water

    mpp = grid.metres_per_px
    straight = math.hypot(mission.goal[0] - mission.start[0], mission.goal[1] - mission.start[1]) * mpp
    check_on_water(targets, grid, TRAFFIC_HORIZON * straight / speed_mps, "traffic")
    t0 = 0.0
    if margin is not None and margin.lead_in is not None:
        lead = math.hypot(margin.inner.start[0] - margin.lead_in[0], margin.inner.start[1] - margin.lead_in[1])
        t0 = lead * mpp / speed_mps
    return Traffic(targets, speed_mps / mpp, rules_m.in_units(mpp), t0_s=t0)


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
    agent: Any, cfg: TrainConfig, grid: OccupancyGrid, scenarios: list[Scenario], speed: float, lookahead: int = 0,
    clearance_px: float = 0.0, traffic: Traffic | None = None,
) -> tuple[MissionRollouts, BatchedCore]:  # fmt: skip
    """A trained generalist's greedy episodes on given missions of one map, all at once (one env each), with a
    ``lookahead`` of that many steps per decision (0: none; see :func:`usvnav.training.rollout.greedy_paths`).
    ``clearance_px``: a safety margin the vessels keep from land (they sense, shield and collide with the margin
    as land, and their chart is the geodesic that keeps it; :mod:`usvnav.planners.clearance`); the missions are
    then the planners' ``inner`` ones, outside the margin. ``traffic``: the targets to share the water with
    (:func:`usvnav.planners.rl_traffic.traffic_paths`, over ``lookahead`` steps, or as many as the rules' risk
    window ``risk_tcpa_s`` spans if that is more)."""
    from dataclasses import replace

    from usvnav.envs.generalist import GeneralistConfig, GeneralistCore
    from usvnav.maps.missions import mission_pool

    assert isinstance(cfg.env, GeneralistConfig)
    env = replace(cfg.env, speed=(float(speed), float(speed)))
    fields = None
    if clearance_px > 0:
        from usvnav.maps.margin import MarginMap
        from usvnav.planners.clearance import MarginMission, coarse_field

        keep = MarginMap.build(grid, clearance_px)
        fields = [coarse_field(MarginMission(keep, sc, sc)) for sc in scenarios]
    pool = mission_pool(grid, scenarios, fields=fields)
    core = GeneralistCore([grid], len(scenarios), env, autoreset=False, pool=pool, keep_px=clearance_px)
    start = np.array([sc.start for sc in scenarios], np.float64)
    core.set_missions(np.arange(len(scenarios)), start, np.full(len(scenarios), float(speed)))
    if traffic is not None:
        from usvnav.planners.rl_traffic import traffic_paths

        dt = float(speed) / traffic.own_speed_px_s
        horizon = max(lookahead, math.ceil(traffic.rules.risk_tcpa_s / dt))  # it sees as far as a risk is judged
        return traffic_paths(core, agent, traffic.targets, np.full(len(scenarios), dt), traffic.rules, horizon,
                             traffic.avoidance, traffic.t0_s), core  # fmt: skip
    return greedy_paths(core, agent, lookahead), core


def plan_rl_json(
    agent: Any,
    cfg: TrainConfig,
    grid: OccupancyGrid,
    mission: Scenario,
    map_name: str,
    speed: float,
    lookahead: int = 0,
    margin: Any = None,
    traffic: Traffic | None = None,
) -> dict[str, Any]:
    """A trained generalist on one mission (``lookahead``: steps simulated ahead per decision, 0: none), in the
    shape of ``usvnav eval``'s JSON (lat/lon on georeferenced maps), with the path's length against the
    fast-marching geodesic and the time per decision. ``margin``: a
    :class:`usvnav.planners.clearance.MarginMission` to keep (the policy sails its ``inner`` mission with the
    margin as land; the legs out of and into the margin, if any, join the path)."""
    from usvnav.evaluation.metrics import path_metrics
    from usvnav.maps.geodesic import geodesic_field
    from usvnav.planners.common import with_headings

    sail = mission if margin is None else margin.inner
    keep = 0.0 if margin is None else margin.clearance_px
    ro, core = plan_missions(agent, cfg, grid, [sail], speed, lookahead, keep, traffic)
    n = int(ro.steps[0])
    path = ro.paths[: n + 1, 0]
    if margin is None:
        geo = geodesic_field(grid, mission, 2)[int(mission.start[1]), int(mission.start[0])]
    else:
        from usvnav.planners.clearance import margin_geodesic_at_start, with_leads

        geo = margin_geodesic_at_start(margin)
        if margin.lead_in is not None or margin.lead_out is not None:
            path = with_headings(with_leads(margin, path[:, :2], bool(ro.success[0])), mission.start[2])
    geodesic = float("nan") if np.ma.is_masked(geo) or not np.isfinite(geo) else float(geo)
    metrics = path_metrics(grid, path)  # the map's raster: the core's is the atlas's, offset
    sailed = float(np.hypot(*np.diff(ro.paths[: n + 1, 0, :2], axis=0).T).sum())
    metrics.update(
        geodesic_px=geodesic,
        ratio_to_geodesic=sailed / geodesic if geodesic > 0 else float("nan"),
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
