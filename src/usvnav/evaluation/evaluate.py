"""Greedy rollouts of a trained run, in the eval-JSON shape of docs/reference/run-directory.md, and the files
``usvnav eval`` and ``usvnav train`` write after training (``eval.json`` and the figures)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from usvnav.envs.core import BatchedCore
from usvnav.envs.formation import FormationConfig
from usvnav.envs.single import SingleUSVConfig
from usvnav.evaluation.export import add_lat_lon
from usvnav.evaluation.metrics import add_sea, rollout_metrics
from usvnav.evaluation.plots import (
    plot_pair_distances,
    plot_training_curve,
    plot_trajectories,
    plot_trajectory_grid,
    write_joint_actions_csv,
)
from usvnav.io import atomic_write_json
from usvnav.maps.grid import MapError, OccupancyGrid
from usvnav.training import runs
from usvnav.training.config import TrainConfig
from usvnav.training.rollout import Rollout, greedy_missions, greedy_rollout


def rollout_json(cfg: TrainConfig, core: BatchedCore, ro: Rollout) -> dict[str, Any]:
    """The eval JSON of a rollout (start state first in every vessel's path), lat/lon on georeferenced maps."""
    s = core.scenario
    result: dict[str, Any] = {
        "map": cfg.map,
        "kind": cfg.kind,
        "mode": cfg.env.mode if isinstance(cfg.env, FormationConfig) else None,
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
    if isinstance(cfg.env, SingleUSVConfig) and cfg.env.sea:
        add_sea(result, core, ro)
    return add_lat_lon(result, core.grid)


def evaluate_missions(run_dir: str | Path) -> dict[str, Any]:
    """Greedy episodes of a generalist run on its held-out evaluation missions (the ones training evaluated)."""
    cfg = runs.load_config(run_dir)
    core = cfg.make_core(None, cfg.eval_envs, evaluation=True)
    agent = runs.load_policy(run_dir, cfg)
    outcome = greedy_missions(core, agent)
    return {"map": cfg.map, "kind": cfg.kind, "speed": cfg.env.speed, "missions": core.num_envs, **outcome}


def evaluate_run(run_dir: str | Path, sea: dict[str, str | None] | None = None) -> tuple[dict[str, Any], OccupancyGrid]:
    """Greedy rollout from the scenario start of a trained run (in another ``sea``: :func:`with_sea`). Returns
    the eval JSON dict and the map."""
    cfg = with_sea(runs.load_config(run_dir), sea or {}, str(Path(run_dir)))
    try:
        grid = cfg.load_grid()
    except MapError as exc:
        raise runs.RunError(f"{Path(run_dir) / runs.CONFIG}: map {cfg.map!r}: {exc}") from None
    core = cfg.make_core(grid, 1, evaluation=True)
    agent = runs.load_policy(run_dir, cfg)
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


TRAJECTORY_FIGURE = "trajectory.png"
PAIRS_FIGURE = "pair_distances.png"
ACTIONS_TABLE = "actions.csv"
MEMBERS_FIGURE = "members.png"


def eval_outputs(run: Path, json_path: Path | None = None, plot_path: Path | None = None) -> dict[str, Path]:
    """Every file :func:`write_eval` with these arguments writes, and only those, in the order it writes them:
    what each is (``--json``, ``--plot``, or what the file holds) -> its path. The eval JSON; for a run on a map
    the trajectory figure, for a formation its pair-distance figure and joint-action table (in the run
    directory), and, with the default figure, a population's members figure. A generalist writes its JSON alone
    (judged on its held-out missions, it has no single trajectory to draw)."""
    cfg = runs.load_config(run)
    files = {"--json": json_path or run / runs.EVAL}
    if not cfg.env.uses_map:
        return files
    files["--plot"] = plot_path or run / TRAJECTORY_FIGURE
    if cfg.kind == "formation":
        files["the pair-distance figure"] = run / PAIRS_FIGURE
        files["the joint-action table"] = run / ACTIONS_TABLE
    if plot_path is None and _member_folders(run):
        files["the members figure"] = run / MEMBERS_FIGURE
    return files


def write_eval(
    run: Path, json_path: Path | None = None, plot_path: Path | None = None, sea: dict[str, str | None] | None = None
) -> dict[str, Any]:
    """Evaluate a run and write its eval JSON and trajectory figure (default: in the run directory), plus the
    pair-distance figure and joint-action table (the paper's Table 3) of a formation: the files of
    :func:`eval_outputs`, each through :mod:`usvnav.io`. A generalist run is judged on its held-out missions (no
    single trajectory to draw). ``sea``: another vessel, current or wind to evaluate a single-USV run in
    (:func:`with_sea`)."""
    files = eval_outputs(run, json_path, plot_path)
    if "--plot" not in files:  # a generalist
        if sea and any(v is not None for v in sea.values()):
            raise runs.RunError(f"{run}: a generalist run has no sea model yet: --vessel, --current and --wind "
                                "apply to single-USV runs")  # fmt: skip
        result = evaluate_missions(run)
        atomic_write_json(files["--json"], result, indent=1)
        return result
    result, grid = evaluate_run(run, sea)
    atomic_write_json(files["--json"], result, indent=1)
    plot_trajectories(grid, result, files["--plot"])
    if "the pair-distance figure" in files:
        plot_pair_distances(result, files["the pair-distance figure"])
        write_joint_actions_csv(result, files["the joint-action table"])
    if "the members figure" in files:
        plot_members(run)
    return result


def _member_folders(run: Path) -> list[Path]:
    """The member run directories of a population (``--population K``) that hold a policy, in member order."""
    from usvnav.training.population import MEMBERS

    found = (p for p in (run / MEMBERS).glob("*") if p.name.isdigit() and (p / runs.POLICY).is_file())
    return sorted(found, key=lambda p: int(p.name))


def plot_members(run: Path) -> Path | None:
    """A population's (``--population K``) members' greedy routes side by side, the kept one named:
    ``RUN/members.png``, the routes among which the run chose (None: the run has no members)."""
    folders = _member_folders(run)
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
