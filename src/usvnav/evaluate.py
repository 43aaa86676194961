"""Greedy rollouts of a trained run and their metrics, in the eval-JSON shape of SPEC 7."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.dqn import DQNAgent
from usvnav.envs.single import OBS_DIM, SINGLE_ACTIONS_DEG, SingleUSVCore
from usvnav.maps import load_map
from usvnav.maps.geometry import CollisionRaster
from usvnav.maps.grid import MapError, OccupancyGrid
from usvnav.train import TrainConfig, greedy_rollout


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


def load_agent(run_dir: str | Path, cfg: TrainConfig) -> DQNAgent:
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
    agent = DQNAgent(OBS_DIM, SINGLE_ACTIONS_DEG.size, cfg.dqn, np.random.default_rng(0))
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


def evaluate_run(run_dir: str | Path) -> tuple[dict[str, Any], OccupancyGrid]:
    """Greedy rollout from the scenario start of a trained run. Returns the eval JSON dict and the map."""
    cfg = load_config(run_dir)
    try:
        grid = load_map(cfg.map)
    except MapError as exc:
        raise RunError(f"{Path(run_dir) / 'config.json'}: map {cfg.map!r}: {exc}") from None
    agent = load_agent(run_dir, cfg)
    core = SingleUSVCore(grid, 1, replace(cfg.env_config(), random_start=False), autoreset=False)
    success, collision, steps, path = greedy_rollout(core, agent)
    actions = [int(round(math.degrees(d))) for d in np.diff(path[:, 2])]
    s = core.scenario
    result: dict[str, Any] = {
        "map": cfg.map,
        "goal": [s.goal[0], s.goal[1]],
        "goal_half": s.goal_half,
        "speed": cfg.speed,
        "success": success,
        "collision": collision,
        "steps": steps,
        "vessels": [{"name": "usv", "path": [[float(v) for v in p] for p in path]}],
        "metrics": {
            **path_metrics(grid, path, core.raster),
            "heading_changes_deg": [((a + 180) % 360) - 180 for a in actions],
        },
    }
    return result, grid
