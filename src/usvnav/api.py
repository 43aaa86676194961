"""usvnav's public Python API: load a map and a policy, plan a route, train and load runs. The command line is a
thin layer over these functions; ``import usvnav`` re-exports them (lazily: nothing heavy is imported until used).

>>> import usvnav
>>> route = usvnav.plan("poole")                      # the shipped generalist on Poole's own mission
>>> route.success, route.length_m, route.min_clearance_m
>>> route.to_qgc_wpl("poole.waypoints")               # a QGroundControl / ArduPilot mission
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from usvnav.maps import DEFAULT_MAP, LatLon, MapError, OccupancyGrid, load_map
from usvnav.maps.grid import Scenario
from usvnav.planners import LOOKAHEAD, METHOD_OPTIONS, METHODS
from usvnav.planners.memory import DEFAULT_PLAN_BUDGET_GB, check_plan_memory
from usvnav.planners.route import Route
from usvnav.training.config import TrainConfig
from usvnav.validate import MAX_STEP_PX

RL_SPEED_PX = 25.0
"""The generalist's step length (px) when none is given: inside the 15-35 px range it was trained on."""

Point = Sequence[float] | LatLon


def load_policy(path: str | Path | None = None) -> Any:
    """The trained policy of a run directory (None: the shipped generalist) as a numpy
    :class:`usvnav.learners.base.Policy` (``predict(obs, mask)`` as in Stable-Baselines3; ``.config`` is the
    run's :class:`TrainConfig`)."""
    from usvnav.training.runs import load_policy as load

    return load(path)


def _resolve_map(map: str | Path | OccupancyGrid | Any) -> tuple[OccupancyGrid, str, float | None, str]:
    """(grid, name, the scenario's speed or None, the scenario's task) of a map, an occupancy array (True = land,
    row 0 the south edge), a map name or a scenario name."""
    if isinstance(map, OccupancyGrid):
        return map, map.name, None, "single"
    if not isinstance(map, str | Path):
        import numpy as np

        grid = OccupancyGrid(np.asarray(map, bool), "array")
        return grid, grid.name, None, "single"
    from usvnav.experiments.scenarios import SCENARIOS

    if str(map) in SCENARIOS:
        sc = SCENARIOS[str(map)]
        return load_map(sc.map), sc.map, sc.speed, sc.kind
    return load_map(map), str(map), None, "single"


from usvnav.traffic.files import KNOT_MPS  # noqa: E402 (one knot in m/s, where traffic files read knots)


@dataclass(frozen=True)
class _Units:
    """A plan's lengths and speeds in the map's px, from the options in the user's units (:func:`_units`)."""

    step_px: float | None
    """The step length (rl: the policy's; fmm, astar, apf: the turn-feasibility count's), None: the default."""
    speed_mps: float | None
    """The speed the route is timed at (m/s), None: untimed (a map without a scale)."""
    clearance_px: float
    """The safety margin (px; 0: none)."""


def _units(
    grid: OccupancyGrid, method: str, speed: float | None, leg_m: float | None, speed_mps: float | None,
    speed_kn: float | None, step_s: float | None, clearance_m: float | None, clearance_px: float | None,
    vessel: str | None = None,
) -> _Units:  # fmt: skip
    """The SI options of a map with a scale, the px options of one without (a value in the other unit is refused
    in one line, never misread), and their defaults."""
    from usvnav.planners import DEFAULT_CLEARANCE_M, DEFAULT_CLEARANCE_PX
    from usvnav.sea.vessel import VESSELS

    for name, value in (("leg_m", leg_m), ("speed_mps", speed_mps), ("speed_kn", speed_kn), ("step_s", step_s),
                        ("clearance_m", clearance_m), ("clearance_px", clearance_px)):  # fmt: skip
        low = 0.0 if name.startswith("clearance") else 1e-9
        if value is not None and not (math.isfinite(value) and value >= low):
            raise ValueError(f"{name} must be a {'non-negative' if low == 0 else 'positive'} number, got {value}")
    if speed_mps is not None and speed_kn is not None:
        raise ValueError("give the speed in m/s (speed_mps) or in knots (speed_kn), not both")
    v = speed_kn * KNOT_MPS if speed_kn is not None else speed_mps
    if grid.has_scale:
        mpp = grid.metres_per_px
        if speed is not None:
            raise ValueError(
                f"speed is a step length in px, for maps without a scale; map {grid.name!r} has one ({mpp:.2f} m/px): "
                "give leg_m (the step in metres), or speed_mps / speed_kn with step_s (the decision interval in s)"
            )
        if clearance_px is not None:
            raise ValueError(f"map {grid.name!r} has a scale ({mpp:.2f} m/px): give the margin in metres (clearance_m)")
        if leg_m is not None and step_s is not None:
            raise ValueError("give the step as a length (leg_m) or as a time at the speed (step_s), not both")
        if step_s is not None and v is None:
            raise ValueError("a decision interval (step_s) needs speed_mps or speed_kn")
        step = leg_m / mpp if leg_m is not None else (v * step_s / mpp if step_s is not None and v else None)
        if step is not None and not 0.1 <= step <= MAX_STEP_PX:
            raise ValueError(f"the step must be {0.1 * mpp:.1f} to {MAX_STEP_PX * mpp:.0f} m on map {grid.name!r} "
                             f"({mpp:.2f} m/px), got {step * mpp:.1f} m")  # fmt: skip
        timed = v if v is not None else (VESSELS["otter"].speed_mps if method != "time-optimal" else None)
        margin = (DEFAULT_CLEARANCE_M if clearance_m is None else clearance_m) / mpp
        return _Units(step, timed, margin)
    if vessel is not None and method != "time-optimal":
        raise ValueError(f"vessel shapes a trajectory in metres and seconds: {grid.name!r} has no scale")
    for name, value in (("leg_m", leg_m), ("speed_mps", speed_mps), ("speed_kn", speed_kn), ("step_s", step_s),
                        ("clearance_m", clearance_m)):  # fmt: skip
        if value is not None:
            raise ValueError(f"{name} needs a map with a scale in metres; {grid.name!r} has none (px options: speed, "
                             "clearance_px)")  # fmt: skip
    if speed is not None and not 0.1 <= speed <= MAX_STEP_PX:
        raise ValueError(f"speed must be a step length of 0.1 to {MAX_STEP_PX} px, got {speed}")
    return _Units(speed, None, DEFAULT_CLEARANCE_PX if clearance_px is None else float(clearance_px))


def plan(
    map: str | Path | OccupancyGrid | Any = DEFAULT_MAP,
    start: Point | None = None,
    goal: Point | None = None,
    method: str = "rl",
    *,
    policy: str | Path | Any | None = None,
    speed: float | None = None,
    leg_m: float | None = None,
    speed_mps: float | None = None,
    speed_kn: float | None = None,
    step_s: float | None = None,
    lookahead: int | None = None,
    goal_half: float | None = None,
    clearance_m: float | None = None,
    clearance_px: float | None = None,
    current: str | None = None,
    wind: str | None = None,
    vessel: str | None = None,
    depart_h: float | None = None,
    traffic: str | Path | Any | None = None,
    domain_m: float | None = None,
    memory_budget_gb: float = DEFAULT_PLAN_BUDGET_GB,
) -> Route:
    """Plan one mission on ``map`` (a map, its name or path, or a paper scenario's name, which also sets the speed).

    ``start`` and ``goal``: px (``(x, y[, heading_deg])``, heading counter-clockwise from the map's +x) or
    :class:`usvnav.maps.LatLon` ``(lat, lon[, bearing_deg])``, the bearing true; neither: the map's own mission;
    a start without a heading faces the goal. ``goal_half``: the goal area's half-size (px, or metres for a
    LatLon goal). ``method``: ``rl`` (a generalist, by default the shipped one, or ``policy``: a run directory or
    a loaded policy; ``lookahead`` steps simulated ahead per decision, default
    :data:`usvnav.planners.LOOKAHEAD`), ``fmm``, ``astar``, ``apf``, or ``time-optimal`` (the fastest route for
    ``vessel`` in ``current`` and ``wind``, departing ``depart_h`` h into the field's time, at its own speed).

    ``traffic`` (rl, a map with a scale): other vessels to share the water with, a traffic file (CSV of SPEC
    section 9 in px or lat/lon, or AIS NMEA) or :class:`usvnav.traffic.Targets` in px and px/s. The lookahead
    simulates them as they are given (constant velocity, or their track) and keeps the collision regulations
    (:mod:`usvnav.planners.rl_traffic`); the route is timed (``t_s``), carries every target's path and is judged
    target by target (``metrics.encounters``: CPA, encounter, rule, compliance, ship-domain intrusion against a
    circle of ``domain_m`` metres, default :data:`usvnav.traffic.DEFAULT_DOMAIN_M`). A target that touches land is
    refused; a collision with one fails the plan.

    Every route keeps a safety margin from land along its whole length: ``clearance_m`` metres on a map with a
    scale (default :data:`usvnav.planners.DEFAULT_CLEARANCE_M`), ``clearance_px`` (default 2) on one without; 0:
    none. A start or goal inside the margin is left or entered by the shortest way (the route says so); a mission
    no route can sail keeping the margin fails with the narrowest passage of the widest route and where it is.

    Units: with a scale the step is ``leg_m`` metres, or ``speed_mps`` (or ``speed_kn``) times ``step_s`` s, and
    the route is timed at that speed (default the Otter's 3 m/s); without one the step is ``speed`` px (rl: the
    policy's step; fmm, astar, apf: the turn-feasibility count's). An unused option, one in the other unit, a
    mission that cannot be sailed or one over ``memory_budget_gb`` (refused before its arrays) is an error.
    """
    from usvnav.maps.missions import mission_on
    from usvnav.planners.clearance import MarginError
    from usvnav.planners.route import failed_route

    _check_options(method, {"policy": policy, "lookahead": lookahead, "current": current, "wind": wind,
                            "vessel": vessel, "depart_h": depart_h, "speed": speed, "leg_m": leg_m,
                            "speed_mps": speed_mps, "speed_kn": speed_kn, "step_s": step_s, "traffic": traffic,
                            "domain_m": domain_m})  # fmt: skip
    grid, name, scenario_speed, task = _resolve_map(map)
    units = _units(grid, method, speed, leg_m, speed_mps, speed_kn, step_s, clearance_m, clearance_px, vessel)
    sea_traffic = _traffic(grid, traffic, domain_m, units.speed_mps)
    check_plan_memory(grid, method, units.clearance_px, memory_budget_gb)  # before any array of the plan
    # a start or goal within the margin is left and entered by the shortest way: plain water suffices here
    mission = mission_on(grid, start, goal, goal_half, margin=0 if units.clearance_px > 0 else 2)
    try:
        route = _dispatch(grid, mission, name, method, units.step_px or scenario_speed, units.clearance_px, task,
                          policy, lookahead, (current, wind, vessel, depart_h), sea_traffic)  # fmt: skip
    except MarginError as error:
        return failed_route(grid, mission, name, method, str(error))
    route = _timed(route, units.speed_mps, calm=not (current or wind), vessel=vessel)
    return route if sea_traffic is None else route.with_traffic(sea_traffic[0], sea_traffic[1])


def _traffic(grid: OccupancyGrid, traffic: Any, domain_m: float | None, speed_mps: float | None) -> Any:
    """(targets in px, rules in metres, own speed m/s) of the ``traffic`` option (None: none)."""
    if traffic is None:
        if domain_m is not None:
            raise ValueError("domain_m is the ship domain of a plan with traffic: give traffic too")
        return None
    from dataclasses import replace

    from usvnav.traffic import DEFAULT_DOMAIN_M, Rules
    from usvnav.traffic.files import read_traffic

    if not grid.has_scale:
        raise ValueError(f"traffic moves in metres and seconds: map {grid.name!r} has no scale")
    if domain_m is not None and not (math.isfinite(domain_m) and domain_m > 0):
        raise ValueError(f"domain_m must be a positive number of metres, got {domain_m}")
    rules = replace(Rules(), domain_radius=DEFAULT_DOMAIN_M if domain_m is None else float(domain_m))
    assert speed_mps is not None  # a map with a scale times every route
    return read_traffic(traffic, grid), rules, float(speed_mps)


def _timed(route: Route, speed_mps: float | None, calm: bool, vessel: str | None) -> Route:
    """A route timed at ``speed_mps`` (the time-optimal planner times its own) with, in calm water on a map with a
    scale, the trajectory ``vessel`` follows (:meth:`Route.with_trajectory`)."""
    if speed_mps is not None and route.method != "time-optimal":
        route = route.timed(speed_mps)
    if route.success and route.grid.has_scale and calm and len(route.path_px) > 1:
        route = route.with_trajectory(vessel)
    return route


def _dispatch(
    grid: OccupancyGrid, mission: Scenario, name: str, method: str, step: float | None, clearance_px: float,
    task: str, policy: Any, lookahead: int | None, sea: tuple[Any, Any, Any, Any], traffic: Any = None,
) -> Route:  # fmt: skip
    if mission.in_goal(mission.start[0], mission.start[1]):  # already there: a defined case, not a 0/0
        from usvnav.planners.route import arrived_route

        _check_inputs(grid, method, policy, sea)  # no move is needed, but the inputs are checked as for one
        return arrived_route(grid, mission, name, method)
    if method == "rl":
        return _plan_rl(grid, mission, name, step or RL_SPEED_PX, policy, lookahead, clearance_px, traffic)
    if method == "time-optimal":
        return _plan_time_optimal(grid, mission, name, clearance_px, *sea)
    return _plan_search(grid, mission, name, method, step, clearance_px, task)


def _check_inputs(grid: OccupancyGrid, method: str, policy: Any, sea: tuple[Any, Any, Any, Any]) -> None:
    """What a plan would load, loaded and checked without planning: the policy of ``rl``, the sea of
    ``time-optimal`` (its current and wind parsed on ``grid``)."""
    if method == "rl":
        _generalist(policy)
    elif method == "time-optimal":
        from usvnav.sea.currents import parse_current

        parse_current(sea[0], grid, sea[1])


def _generalist(policy: Any) -> Any:
    """The generalist of ``policy`` (a loaded policy, a run directory, None: the shipped one); ValueError if it is
    not a generalist's."""
    from usvnav.learners.base import Policy
    from usvnav.training.runs import load_generalist

    agent = policy if isinstance(policy, Policy) else load_generalist(policy)
    if agent.config is None or agent.config.kind != "generalist":
        raise ValueError("rl planning needs a generalist policy (from a generalist run directory)")
    return agent


def _check_options(method: str, given: dict[str, Any]) -> None:
    from usvnav.sea.vessel import VESSELS

    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if given.get("vessel") is not None and given["vessel"] not in VESSELS:
        raise ValueError(f"vessel must be one of {', '.join(VESSELS)}, got {given['vessel']!r}")
    unused = sorted(k for k, v in given.items() if v is not None and k not in METHOD_OPTIONS[method])
    if unused:
        raise ValueError(f"{method} planning does not use {', '.join(unused)}"
                         + (" (the vessel sails at its own speed)" if method == "time-optimal" else ""))  # fmt: skip


def _margin(grid: OccupancyGrid, mission: Scenario, clearance_px: float) -> Any:
    """The mission inside the margin (None: no margin); :class:`usvnav.planners.clearance.MarginError` with the
    reason where no route keeps it."""
    from usvnav.planners.clearance import (
        MarginError,
        length_text,
        margin_geodesic_at_start,
        margin_mission,
        no_margin_reason,
    )

    if clearance_px <= 0:
        return None
    mm = margin_mission(grid, mission, clearance_px)
    if not math.isfinite(margin_geodesic_at_start(mm)):
        reason = no_margin_reason(grid, mm.inner, clearance_px)
        raise MarginError(reason or f"no route keeps {length_text(grid, clearance_px)} from land")
    return mm


def _plan_rl(
    grid: OccupancyGrid, mission: Scenario, name: str, speed: float, policy: Any, lookahead: int | None,
    clearance_px: float, traffic: Any = None,
) -> Route:  # fmt: skip
    from usvnav.planners.rl import check_sailable, plan_rl_json, traffic_for
    from usvnav.planners.route import margin_outcome

    agent = _generalist(policy)
    check_sailable(grid, mission, float(speed))
    steps = LOOKAHEAD if lookahead is None else int(lookahead)
    if steps < 0:
        raise ValueError(f"lookahead must be >= 0 steps, got {lookahead}")
    mm = _margin(grid, mission, clearance_px)
    sea = None if traffic is None else traffic_for(grid, mission, mm, *traffic)
    result = plan_rl_json(agent, agent.config, grid, mission, name, float(speed), steps, mm, sea)
    return Route(margin_outcome(result, grid, mm), grid, mission)


def _plan_time_optimal(
    grid: OccupancyGrid, mission: Scenario, name: str, clearance_px: float, current: str | None,
    wind: str | None, vessel: str | None, depart_h: float | None,
) -> Route:  # fmt: skip
    from usvnav.planners.route import margin_outcome
    from usvnav.planners.time_optimal import time_optimal_json, time_optimal_plan
    from usvnav.sea.currents import parse_current
    from usvnav.sea.vessel import VESSELS

    model = VESSELS.get(vessel or "otter")
    if model is None:
        raise ValueError(f"vessel must be one of {', '.join(VESSELS)}, got {vessel!r}")
    field = parse_current(current, grid, wind)
    t0 = 3600.0 * (depart_h or 0.0)
    mm = _margin(grid, mission, clearance_px)
    if mm is None:
        plan = time_optimal_plan(grid, mission, field, model.speed_mps, t0)
    else:  # the inner mission departs when the vessel has left the margin
        from usvnav.planners.time_optimal import lead_in_s, with_time_optimal_leads

        mpp = grid.metres_per_px
        depart = lead_in_s(mm, field, model.speed_mps, mpp, t0)
        inner = time_optimal_plan(grid, mm.inner, field, model.speed_mps, depart, keep=mm.keep)
        plan = with_time_optimal_leads(inner, mm, field, model.speed_mps, mpp, t0)
    result = time_optimal_json(grid, mission, plan, name, model.name, current, wind)
    return Route(margin_outcome(result, grid, mm), grid, mission)


def _plan_search(
    grid: OccupancyGrid, mission: Scenario, name: str, method: str, speed: float | None, clearance_px: float,
    task: str,
) -> Route:  # fmt: skip
    from dataclasses import replace

    from usvnav.envs.formation import FormationConfig
    from usvnav.envs.single import SingleUSVConfig
    from usvnav.planners.apf import apf_plan
    from usvnav.planners.astar import grid_plan
    from usvnav.planners.common import SPACING_PX, plan_json, resample
    from usvnav.planners.fmm import fmm_plan
    from usvnav.planners.route import margin_outcome

    env = FormationConfig if task == "formation" else SingleUSVConfig
    mm = _margin(grid, mission, clearance_px)
    if mm is None:
        plan = {"fmm": fmm_plan, "astar": grid_plan, "apf": apf_plan}[method](grid, mission, margin=2)
    else:
        from usvnav.planners.clearance import search_on_margin, with_leads

        plan = search_on_margin(method, mm)  # resampled before the legs out of and into the margin join it
        pts = resample(plan.points, SPACING_PX) if len(plan.points) > 1 else plan.points
        plan = replace(plan, points=with_leads(mm, pts, plan.success))
    result = plan_json(grid, mission, plan, name, speed or env().speed, env.max_turn_deg,
                       spacing_px=SPACING_PX if mm is None else 0.0)  # fmt: skip
    return Route(margin_outcome(result, grid, mm), grid, mission)


def train_config(task: str, scenario: str | None = None, preset: str | None = None, **settings: Any) -> TrainConfig:
    """The config ``usvnav train TASK`` resolves: the task's defaults (what ``TrainConfig()`` and friends hold),
    then ``preset`` (e.g. ``"paper"``), then the paper ``scenario``'s own settings, then ``settings`` (any setting
    of the task by its name, as the flags: ``map="poole"``, ``episodes=500``, ``lr=1e-3``, ...)."""
    from usvnav.experiments.scenarios import scenario as named_scenario
    from usvnav.training.config import resolve_config

    base: dict[str, Any] = {}
    if scenario is not None:
        sc = named_scenario(scenario)
        if sc.kind != task:
            raise ValueError(f"scenario {scenario} is a {sc.kind} scenario, not {task}")
        if settings.get("mode", sc.mode) != sc.mode:
            raise ValueError(f"scenario {scenario} is {sc.mode}-shape, not {settings['mode']}")
        base = sc.settings_for(settings.get("algo"))
    return resolve_config(task, preset, {**base, **{k: v for k, v in settings.items() if v is not None}})


@dataclass(frozen=True)
class Run:
    """A run directory of ``usvnav train``: its config, training metrics, summary and trained policy."""

    path: Path
    evaluation: dict[str, Any] | None = field(default=None, compare=False, repr=False)
    """The greedy evaluation :func:`train` wrote (``eval.json``), on the run it returns."""

    @classmethod
    def load(cls, path: str | Path) -> Run:
        """The run in ``path`` (:class:`usvnav.training.runs.RunError` if it holds none)."""
        from usvnav.training.runs import load_config

        load_config(path)
        return cls(Path(path))

    @property
    def config(self) -> TrainConfig:
        from usvnav.training.runs import load_config

        return load_config(self.path)

    @property
    def summary(self) -> dict[str, Any] | None:
        """The training summary (``summary.json``: episodes, steps, wall time, solved), None while training."""
        from usvnav.training.runs import SUMMARY

        path = self.path / SUMMARY
        return json.loads(path.read_text()) if path.is_file() else None

    @property
    def metrics(self) -> dict[str, Any]:
        """Per-episode training metrics (``metrics.csv``) as arrays by column."""
        from usvnav.training.runs import METRICS, read_metrics

        return read_metrics(self.path / METRICS)

    @property
    def policy(self) -> Any:
        """The trained policy (numpy; :func:`load_policy`)."""
        return load_policy(self.path)

    def evaluate(
        self, vessel: str | None = None, current: str | None = None, wind: str | None = None
    ) -> dict[str, Any]:
        """The greedy rollout of ``usvnav eval`` (its JSON), from the run's mission or on its held-out missions
        (a generalist); in the run's sea unless ``vessel``, ``current`` or ``wind`` are given."""
        from usvnav.evaluation.evaluate import evaluate_run

        result, _ = evaluate_run(self.path, {"vessel": vessel, "current": current, "wind": wind})
        return result


def train(
    task: str | TrainConfig,
    out: str | Path,
    *,
    scenario: str | None = None,
    preset: str | None = None,
    resume: bool = False,
    progress: bool = False,
    checkpoint_every_s: float = 60.0,
    tensorboard: bool = False,
    **settings: Any,
) -> Run:
    """Train ``task`` (``"single"``, ``"formation"``, ``"generalist"``, or a :class:`TrainConfig`) into the run
    directory ``out`` and evaluate it, as ``usvnav train`` does; ``resume`` continues an interrupted run there
    with its own config (``episodes`` may raise its budget). The settings are :func:`train_config`'s;
    ``progress`` shows the progress display, ``tensorboard`` also logs to ``out/tensorboard``.

    Raises :class:`usvnav.training.loop.TrainingInterrupted` (a signal; resume it),
    :class:`usvnav.training.loop.TrainingDiverged` (non-finite loss or weights) and, for a population,
    :class:`usvnav.training.population.MemberFailed`; the last checkpoint is intact after each."""
    from usvnav.evaluation.evaluate import finish_run
    from usvnav.maps import check_scenario
    from usvnav.training.loop import train as train_loop
    from usvnav.training.runs import CONFIG, load_config

    out = Path(out)
    if resume:
        if isinstance(task, TrainConfig) or scenario or preset or set(settings) - {"episodes"}:
            raise ValueError("resume continues the run with its own config: give only episodes, if anything")
        cfg = load_config(out)
        if cfg.kind != task:
            raise ValueError(f"run {out} is a {cfg.kind} run, not {task}")
        if settings.get("episodes") is not None:
            from dataclasses import replace

            cfg = replace(cfg, episodes=int(settings["episodes"]))
    else:
        if isinstance(task, TrainConfig):
            if scenario or preset:
                raise ValueError("a TrainConfig is already resolved: give scenario and preset to train_config instead")
            from usvnav.training.config import apply_settings

            cfg = apply_settings(task, settings)
        else:
            cfg = train_config(task, scenario, preset, **settings)
        if cfg.env.uses_map:  # fail before creating anything
            grid = cfg.load_grid()
            if grid.scenario is None:
                raise MapError(
                    f"map {grid.name!r} has no mission: give a start (x, y, heading_deg) and a goal (x, y) in px, "
                    f"or a sidecar {grid.name}.json with a 'scenario' beside the map file"
                )
            check_scenario(grid, grid.scenario)
        if (out / CONFIG).exists():
            raise FileExistsError(f"run directory {out} already holds a run; choose another or resume it")
    train_loop(
        cfg, out, progress=progress, resume=resume, checkpoint_every_s=checkpoint_every_s, tensorboard=tensorboard
    )
    return Run(out, finish_run(out))


__all__ = ["METHODS", "LatLon", "Route", "Run", "load_map", "load_policy", "plan", "train", "train_config"]
