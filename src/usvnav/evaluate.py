"""Greedy rollouts of a trained run, in the eval-JSON shape of the README ("Run directory"), and the files
``usvnav eval`` and ``usvnav train`` write after training (``eval.json`` and the figures)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from usvnav import runs
from usvnav.config import TrainConfig
from usvnav.envs.core import BatchedCore
from usvnav.export import add_lat_lon
from usvnav.io import atomic_write_json
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario
from usvnav.metrics import add_sea, rollout_metrics
from usvnav.plots import (
    plot_pair_distances,
    plot_training_curve,
    plot_trajectories,
    plot_trajectory_grid,
    write_joint_actions_csv,
)
from usvnav.rollout import MissionRollouts, Rollout, greedy_missions, greedy_paths, greedy_rollout


def rollout_json(cfg: TrainConfig, core: BatchedCore, ro: Rollout) -> dict[str, Any]:
    """The eval JSON of a rollout (start state first in every vessel's path), lat/lon on georeferenced maps."""
    s = core.scenario
    result: dict[str, Any] = {
        "map": cfg.map,
        "kind": cfg.kind,
        "mode": getattr(cfg.env, "mode", None),
        "goal": [s.goal[0], s.goal[1]],
        "goal_half": s.goal_half,
        "speed": cfg.env.speed,
        "metres_per_px": core.grid.metres_per_px,
        "success": ro.success,
        "collision": ro.collision,
        "steps": ro.steps,
        "vessels": [
            {"name": name, "path": [[float(v) for v in p] for p in ro.path[:, k]]}
            for k, name in enumerate(core.vessel_names)
        ],
        "metrics": rollout_metrics(core, ro),
    }
    if getattr(cfg.env, "sea", False):
        add_sea(result, core, ro)
    return add_lat_lon(result, core.grid)


def evaluate_missions(run_dir: str | Path) -> dict[str, Any]:
    """Greedy episodes of a generalist run on its held-out evaluation missions (the ones training evaluated)."""
    cfg = runs.load_config(run_dir)
    core = cfg.make_core(None, cfg.eval_envs, evaluation=True)
    agent = runs.load_agent(run_dir, cfg, core.obs_dim, core.n_actions)
    outcome = greedy_missions(core, agent)
    return {"map": cfg.map, "kind": cfg.kind, "speed": cfg.env.speed, "missions": core.num_envs, **outcome}


def plan_missions(
    agent: Any, cfg: TrainConfig, grid: OccupancyGrid, scenarios: list[Scenario], speed: float, lookahead: int = 0
) -> tuple[MissionRollouts, BatchedCore]:
    """A trained generalist's greedy episodes on given missions of one map, all at once (one env each), with a
    ``lookahead`` of that many steps per decision (0: none; see :func:`usvnav.rollout.greedy_paths`)."""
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
    from usvnav.maps.geodesic import geodesic_field
    from usvnav.metrics import path_metrics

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


def evaluate_run(run_dir: str | Path, sea: dict[str, str | None] | None = None) -> tuple[dict[str, Any], OccupancyGrid]:
    """Greedy rollout from the scenario start of a trained run (in another ``sea``: :func:`with_sea`). Returns
    the eval JSON dict and the map."""
    cfg = with_sea(runs.load_config(run_dir), sea or {}, str(Path(run_dir)))
    try:
        grid = cfg.load_grid()
    except MapError as exc:
        raise runs.RunError(f"{Path(run_dir) / runs.CONFIG}: map {cfg.map!r}: {exc}") from None
    core = cfg.make_core(grid, 1, evaluation=True)
    agent = runs.load_agent(run_dir, cfg, core.obs_dim, core.n_actions)
    return rollout_json(cfg, core, greedy_rollout(core, agent)), grid


SEA_SETTINGS = ("vessel", "current", "wind")
"""The settings of a single-USV run that ``usvnav eval`` may change: the sea it is evaluated in."""


def with_sea(cfg: TrainConfig, sea: dict[str, str | None], where: str) -> TrainConfig:
    """``cfg`` with its vessel, current and wind replaced where ``sea`` gives them (keys of :data:`SEA_SETTINGS`;
    None keeps the run's). The observation must keep its shape: a policy trained in calm water has no input for
    a current (:class:`runs.RunError` naming it)."""
    from dataclasses import replace

    from usvnav.envs.single import SingleUSVConfig

    given: dict[str, Any] = {k: v for k, v in sea.items() if v is not None}
    if not given:
        return cfg
    unknown = sorted(set(given) - set(SEA_SETTINGS))
    if unknown:
        raise ValueError(f"unknown sea setting(s) {unknown}; known: {', '.join(SEA_SETTINGS)}")
    if not isinstance(cfg.env, SingleUSVConfig):
        raise runs.RunError(f"{where}: a {cfg.kind} run has no sea model: --vessel, --current and --wind apply to "
                            "single-USV runs")  # fmt: skip
    env = replace(cfg.env, **given)
    if env.obs_dim != cfg.env.obs_dim:
        had = "a current" if cfg.env.current or cfg.env.wind else "calm water"
        raise runs.RunError(
            f"{where}: the policy was trained in {had} and observes {cfg.env.obs_dim} features, this sea gives "
            f"{env.obs_dim}: evaluate a current only on a run trained with one (calm water as 'uniform:0,0')"
        )
    return replace(cfg, env=env)


def write_eval(
    run: Path, json_path: Path | None = None, plot_path: Path | None = None, sea: dict[str, str | None] | None = None
) -> dict[str, Any]:
    """Evaluate a run and write its eval JSON and trajectory figure (default: in the run directory), plus the
    pair-distance figure and joint-action table (the paper's Table 3) of a formation. A generalist run is
    judged on its held-out missions (no single trajectory to draw). ``sea``: another vessel, current or wind to
    evaluate a single-USV run in (:func:`with_sea`)."""
    if not runs.load_config(run).env.uses_map:
        if sea and any(v is not None for v in sea.values()):
            raise runs.RunError(f"{run}: a generalist run has no sea model yet: --vessel, --current and --wind "
                                "apply to single-USV runs")  # fmt: skip
        result = evaluate_missions(run)
        atomic_write_json(json_path or run / runs.EVAL, result, indent=1)
        return result
    result, grid = evaluate_run(run, sea)
    atomic_write_json(json_path or run / runs.EVAL, result, indent=1)
    plot_trajectories(grid, result, plot_path or run / "trajectory.png")
    if result["kind"] == "formation":
        plot_pair_distances(result, run / "pair_distances.png")
        write_joint_actions_csv(result, run / "actions.csv")
    if plot_path is None:
        plot_members(run)
    return result


MEMBERS_FIGURE = "members.png"


def plot_members(run: Path) -> Path | None:
    """A population's (``--population K``) members' greedy routes side by side, the kept one named:
    ``RUN/members.png``, the routes among which the run chose (None: the run has no members)."""
    from usvnav.population import MEMBERS

    folders = sorted((p for p in (run / MEMBERS).glob("*") if (p / runs.POLICY).is_file()), key=lambda p: int(p.name))
    if not folders:
        return None
    summary = run / runs.SUMMARY
    kept = json.loads(summary.read_text(encoding="utf-8")).get("member") if summary.is_file() else None
    panels = []
    for d in folders:
        result, grid = evaluate_run(d)
        length = result["metrics"]["path_length_px"]
        mark = ", kept" if kept is not None and int(d.name) == kept else ""
        panels.append((grid, result, f"member {d.name}{mark}, {length:.0f} px"))
    plot_trajectory_grid(panels, run / MEMBERS_FIGURE, ncols=min(len(panels), 4))
    return run / MEMBERS_FIGURE


def finish_run(run: Path) -> dict[str, Any]:
    """What ``usvnav train`` writes after training: the evaluation and the training curve."""
    result = write_eval(run)
    plot_training_curve(run / runs.METRICS, run / "training_curve.png")
    return result
