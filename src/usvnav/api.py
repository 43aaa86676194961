"""usvnav's public Python API: load a map and a policy, plan a route, train and load runs. The command line is a
thin layer over these functions; ``import usvnav`` re-exports them (lazily: nothing heavy is imported until used).

>>> import usvnav
>>> route = usvnav.plan("poole")                      # the shipped generalist on Poole's own mission
>>> route.success, route.length_m, route.min_clearance_m
>>> route.to_qgc_wpl("poole.waypoints")               # a QGroundControl / ArduPilot mission
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from usvnav.maps import DEFAULT_MAP, LatLon, MapError, OccupancyGrid, load_map
from usvnav.maps.grid import Scenario
from usvnav.planners import LOOKAHEAD, METHOD_OPTIONS, METHODS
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


def plan(
    map: str | Path | OccupancyGrid | Any = DEFAULT_MAP,
    start: Point | None = None,
    goal: Point | None = None,
    method: str = "rl",
    *,
    policy: str | Path | Any | None = None,
    speed: float | None = None,
    lookahead: int | None = None,
    goal_half: float | None = None,
    margin: int | None = None,
    current: str | None = None,
    wind: str | None = None,
    vessel: str | None = None,
    depart_h: float | None = None,
) -> Route:
    """Plan one mission on ``map`` (a map, its name or path, or a paper scenario's name, which also sets the speed).

    ``start`` and ``goal``: px (``(x, y[, heading_deg])``, heading counter-clockwise from the map's +x) or
    :class:`usvnav.maps.LatLon` ``(lat, lon[, bearing_deg])`` on a georeferenced map; neither: the map's own
    mission; a start without a heading faces the goal. ``goal_half``: the goal area's half-size (px, or metres
    for a LatLon goal). ``method``: ``rl`` (a trained generalist, by default the shipped one, or ``policy``: a
    run directory or a loaded policy; ``lookahead`` steps simulated ahead per decision, default
    :data:`usvnav.planners.LOOKAHEAD`), ``fmm``, ``astar``, ``apf`` (land grown by ``margin`` px,
    default 2), or ``time-optimal`` (the fastest route for ``vessel`` in ``current`` and ``wind``, departing
    ``depart_h`` hours into the field's time; its speed is the vessel's). ``speed``: px per step (the policy's
    step for rl; the step of the turn-feasibility count for fmm, astar and apf). ``margin`` also sets how far from
    land the start and goal must be connected through water.

    An option the method does not use is an error, as is a mission that cannot be sailed (:class:`MapError`).
    """
    from usvnav.maps.missions import mission_on

    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    given = {"policy": policy, "lookahead": lookahead, "margin": margin, "current": current, "wind": wind,
             "vessel": vessel, "depart_h": depart_h}  # fmt: skip
    unused = sorted(k for k, v in given.items() if v is not None and k not in METHOD_OPTIONS[method])
    if speed is not None and method == "time-optimal":
        unused.insert(0, "speed (the vessel's own)")
    if unused:
        raise ValueError(f"{method} planning does not use {', '.join(unused)}")
    if speed is not None and not 0.1 <= speed <= MAX_STEP_PX:
        raise ValueError(f"speed must be a step length of 0.1 to {MAX_STEP_PX} px, got {speed}")
    if margin is not None and not 0 <= margin <= 1000:
        raise ValueError(f"margin must be 0 to 1000 px, got {margin}")
    grid, name, scenario_speed, task = _resolve_map(map)
    mission = mission_on(grid, start, goal, goal_half, margin=2 if margin is None else int(margin))
    speed = speed or scenario_speed
    if method == "rl":
        return _plan_rl(grid, mission, name, speed or RL_SPEED_PX, policy, lookahead)
    if method == "time-optimal":
        return _plan_time_optimal(grid, mission, name, margin, current, wind, vessel, depart_h)
    return _plan_search(grid, mission, name, method, speed, 2 if margin is None else margin, task)


def _plan_rl(
    grid: OccupancyGrid, mission: Scenario, name: str, speed: float, policy: Any, lookahead: int | None
) -> Route:
    from usvnav.learners.base import Policy
    from usvnav.planners.rl import check_sailable, plan_rl_json
    from usvnav.training.runs import load_generalist

    agent = policy if isinstance(policy, Policy) else load_generalist(policy)
    if agent.config is None or agent.config.kind != "generalist":
        raise ValueError("rl planning needs a generalist policy (from a generalist run directory)")
    check_sailable(grid, mission, float(speed))
    steps = LOOKAHEAD if lookahead is None else int(lookahead)
    if steps < 0:
        raise ValueError(f"lookahead must be >= 0 steps, got {lookahead}")
    result = plan_rl_json(agent, agent.config, grid, mission, name, float(speed), steps)
    return Route(result, grid, mission)


def _plan_time_optimal(
    grid: OccupancyGrid, mission: Scenario, name: str, margin: int | None, current: str | None,
    wind: str | None, vessel: str | None, depart_h: float | None,
) -> Route:  # fmt: skip
    from usvnav.planners.time_optimal import time_optimal_json, time_optimal_plan
    from usvnav.sea.currents import parse_current
    from usvnav.sea.vessel import VESSELS

    model = VESSELS.get(vessel or "otter")
    if model is None:
        raise ValueError(f"vessel must be one of {', '.join(VESSELS)}, got {vessel!r}")
    field = parse_current(current, grid, wind)
    t0 = 3600.0 * (depart_h or 0.0)
    result = time_optimal_json(
        grid, mission, time_optimal_plan(grid, mission, field, model.speed_mps, t0, margin=2 if margin is None
                                         else margin), name, model.name, current, wind,
    )  # fmt: skip
    return Route(result, grid, mission)


def _plan_search(
    grid: OccupancyGrid, mission: Scenario, name: str, method: str, speed: float | None, margin: int, task: str
) -> Route:
    from usvnav.envs.formation import FormationConfig
    from usvnav.envs.single import SingleUSVConfig
    from usvnav.planners.apf import apf_plan
    from usvnav.planners.astar import grid_plan
    from usvnav.planners.common import plan_json
    from usvnav.planners.fmm import fmm_plan

    env = FormationConfig if task == "formation" else SingleUSVConfig
    planner = {"fmm": fmm_plan, "astar": grid_plan, "apf": apf_plan}[method]
    result = plan_json(grid, mission, planner(grid, mission, margin=margin), name, speed or env().speed,
                       env.max_turn_deg)  # fmt: skip
    return Route(result, grid, mission)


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
