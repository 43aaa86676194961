"""Greedy rollouts of a trained run and their metrics, in the eval-JSON shape of SPEC 7."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.dqn import DQNAgent
from usvnav.envs.formation import JOINT_TABLE, VESSEL_ACTIONS_DEG, VESSEL_NAMES, FormationCore, pair_distances
from usvnav.envs.single import SINGLE_ACTIONS_DEG
from usvnav.maps import load_map
from usvnav.maps.geometry import CollisionRaster
from usvnav.maps.grid import MapError, OccupancyGrid
from usvnav.train import TrainConfig, greedy_rollout, rollout_solves


class RunError(ValueError):
    """A run directory that cannot be used (missing or malformed files); one line naming the problem."""


def load_config(run_dir: str | Path) -> TrainConfig:
    path = Path(run_dir) / "config.json"
    if not Path(run_dir).is_dir():
        raise RunError(f"run directory not found: {run_dir}")
    if not path.is_file():
        raise RunError(f"{path} not found: not a usvnav run directory")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunError(f"{path}: not readable JSON ({exc})") from None
    try:
        return TrainConfig.from_json(data)
    except (ValueError, TypeError) as exc:
        raise RunError(f"{path}: {exc}") from None


def load_agent(run_dir: str | Path, cfg: TrainConfig, obs_dim: int, n_actions: int) -> DQNAgent:
    """The trained online network of a run, from ``policy.safetensors`` (safetensors only, never pickle)."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    path = Path(run_dir) / "policy.safetensors"
    if not path.is_file():
        raise RunError(f"{path} not found: the run has no trained policy yet")
    try:
        tensors = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise RunError(f"{path}: not a readable safetensors file ({exc})") from None
    agent = DQNAgent(obs_dim, n_actions, cfg.dqn, np.random.default_rng(0))
    try:
        agent.online.load_state_dict(tensors)
    except ValueError as exc:
        raise RunError(f"{path}: {exc}") from None
    return agent


def path_metrics(grid: OccupancyGrid, path: np.ndarray, raster: CollisionRaster | None = None) -> dict[str, Any]:
    """Length, clearance and smoothness of one vessel's path ``(T, 3)`` of ``(x, y, phi)``."""
    raster = raster or CollisionRaster.build(grid)
    xy = path[:, :2]
    seg = np.diff(xy, axis=0)
    length = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
    # Clearance sampled every 0.5 px along the path.
    pts = [xy[:1]]
    for a, b in zip(xy[:-1], xy[1:]):
        n = max(int(math.ceil(np.hypot(*(b - a)) * 2)), 1)
        t = np.linspace(0, 1, n + 1)[1:, None]
        pts.append(a + (b - a) * t)
    samples = np.concatenate(pts)
    clearance = float(raster.clearance(samples[:, 0], samples[:, 1]).min())
    dphi = np.diff(path[:, 2])
    dphi = (dphi + np.pi) % (2 * np.pi) - np.pi
    mpp = grid.metres_per_px
    return {
        "path_length_px": length,
        "path_length_m": length * mpp,
        "min_clearance_px": clearance,
        "min_clearance_m": clearance * mpp,
        "heading_change_sum_deg": float(np.degrees(np.abs(dphi)).sum()),
        "max_turn_deg": float(np.degrees(np.abs(dphi)).max()) if dphi.size else 0.0,
    }


def formation_metrics(path: np.ndarray, core: FormationCore) -> dict[str, Any]:
    """Formation metrics of SPEC 4 from a (T + 1, 3, 3) path: pair distances against their ranges."""
    d = pair_distances(path[:, :, 0], path[:, :, 1])
    lo, hi = core.pair_ranges
    excess = np.maximum(lo - d, 0.0) + np.maximum(d - hi, 0.0)
    in_range = excess == 0.0
    names = ("leader-follower_1", "leader-follower_2", "follower_1-follower_2")
    return {
        "pair_distance_px": {n: [float(v) for v in d[:, k]] for k, n in enumerate(names)},
        "pair_range_px": {n: [float(lo[k]), float(hi[k])] for k, n in enumerate(names)},
        "pair_mean_range_error_px": {n: float(excess[:, k].mean()) for k, n in enumerate(names)},
        "pair_fraction_in_range": {n: float(in_range[:, k].mean()) for k, n in enumerate(names)},
        "fraction_steps_all_pairs_in_range": float(in_range.all(axis=1).mean()),
        "min_inter_vessel_distance_px": float(d.min()),
        "narrows": narrows_metrics(path, d, core, names),
    }


def narrows_metrics(path: np.ndarray, d: np.ndarray, core: FormationCore, names: tuple[str, ...]) -> dict[str, Any]:
    """Pair distances inside vs outside narrow water: a step is in the narrows when the open water across the
    leader's track (abeam to port plus starboard) is narrower than the largest allowed pair spread D3 max, i.e.
    where the nominal triangle cannot pass without shrinking (the Portsmouth entrance of Fig. 16)."""
    threshold = float(core.pair_ranges[1].max())
    width = core.passage_width(path[:, 0, 0], path[:, 0, 1], path[:, 0, 2], cap=2 * threshold)
    inside = width < threshold

    def span(sel: np.ndarray) -> dict[str, list[float] | None]:
        return {n: [float(d[sel, k].min()), float(d[sel, k].max())] if sel.any() else None for k, n in enumerate(names)}

    return {
        "threshold_px": threshold,
        "passage_width_px": [float(w) for w in width],
        "steps_inside": int(inside.sum()),
        "pair_min_max_inside_px": span(inside),
        "pair_min_max_outside_px": span(~inside),
    }


def joint_action_rows(actions: np.ndarray) -> list[dict[str, Any]]:
    """The paper's Table 3: per step, the joint action (0-based, and the paper's 1-based number) and the three
    heading changes in degrees."""
    rows = []
    for t, a in enumerate(actions):
        per = VESSEL_ACTIONS_DEG[JOINT_TABLE[int(a)]]
        rows.append(
            {
                "step": t + 1,
                "joint_action": int(a),
                "paper_index": int(a) + 1,
                **{f"{n}_deg": float(v) for n, v in zip(VESSEL_NAMES, per)},
            }
        )
    return rows


def evaluate_run(run_dir: str | Path) -> tuple[dict[str, Any], OccupancyGrid]:
    """Greedy rollout from the scenario start of a trained run. Returns the eval JSON dict and the map."""
    cfg = load_config(run_dir)
    try:
        grid = load_map(cfg.map)
    except MapError as exc:
        raise RunError(f"{Path(run_dir) / 'config.json'}: map {cfg.map!r}: {exc}") from None
    core = cfg.make_core(grid, 1, evaluation=True)
    agent = load_agent(run_dir, cfg, core.obs_dim, core.n_actions)
    ro = greedy_rollout(core, agent)
    s = core.scenario
    vessels = [
        {"name": name, "path": [[float(v) for v in p] for p in ro.path[:, k]]}
        for k, name in enumerate(core.vessel_names)
    ]
    metrics: dict[str, Any] = {
        **path_metrics(grid, ro.path[:, 0], core.raster),
        "solved": rollout_solves(cfg, core, ro),
    }
    if isinstance(core, FormationCore):
        metrics["vessels"] = {
            name: path_metrics(grid, ro.path[:, k], core.raster) for k, name in enumerate(core.vessel_names)
        }
        # Clearance of the formation = of its closest vessel (the path length stays the leader's, SPEC 4).
        metrics["min_clearance_px"] = min(m["min_clearance_px"] for m in metrics["vessels"].values())
        metrics["min_clearance_m"] = metrics["min_clearance_px"] * grid.metres_per_px
        metrics.update(formation_metrics(ro.path, core))
        metrics["joint_actions"] = joint_action_rows(ro.actions)
    else:
        metrics["heading_changes_deg"] = [float(SINGLE_ACTIONS_DEG[a]) for a in ro.actions]
    result: dict[str, Any] = {
        "map": cfg.map,
        "kind": cfg.kind,
        "mode": cfg.mode if cfg.kind == "formation" else None,
        "goal": [s.goal[0], s.goal[1]],
        "goal_half": s.goal_half,
        "speed": cfg.speed,
        "metres_per_px": grid.metres_per_px,
        "success": ro.success,
        "collision": ro.collision,
        "steps": ro.steps,
        "vessels": vessels,
        "metrics": metrics,
    }
    from usvnav.export import add_lat_lon

    return add_lat_lon(result, grid), grid
