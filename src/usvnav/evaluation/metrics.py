"""Metrics of a path or a rollout: length, clearance and smoothness per vessel; for formations the pair distances
against their ranges (paper section III-C), inside and outside narrow water, and the per-step joint actions
(the paper's Table 3)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.core import BatchedCore
from usvnav.envs.formation import JOINT_TABLE, VESSEL_ACTIONS_DEG, VESSEL_NAMES, FormationCore
from usvnav.envs.shape import pair_distances, range_error
from usvnav.envs.single import SINGLE_ACTIONS_DEG
from usvnav.maps.grid import OccupancyGrid
from usvnav.maps.margin import route_clearance
from usvnav.sea.kinematics import wrap_angle
from usvnav.training.rollout import Rollout

PAIR_NAMES = ("leader-follower_1", "leader-follower_2", "follower_1-follower_2")


def path_metrics(grid: OccupancyGrid, path: NDArray[np.float64]) -> dict[str, Any]:
    """Length, clearance and smoothness of one vessel's path ``(T, 3)`` of ``(x, y, phi)``; the clearance is the
    exact least distance from every segment to land or the map's edge (:func:`usvnav.maps.margin.route_clearance`)."""
    xy = path[:, :2]
    seg = np.diff(xy, axis=0)
    length = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
    clearance = route_clearance(grid, xy)
    turns = np.degrees(np.abs(wrap_angle(np.diff(path[:, 2]))))
    mpp = grid.metres_per_px
    return {
        "path_length_px": length,
        "path_length_m": length * mpp,
        "min_clearance_px": clearance,
        "min_clearance_m": clearance * mpp,
        "heading_change_sum_deg": float(turns.sum()),
        "max_turn_deg": float(turns.max()) if turns.size else 0.0,
    }


def formation_metrics(path: NDArray[np.float64], core: FormationCore) -> dict[str, Any]:
    """Formation metrics from a (T + 1, 3, 3) path: pair distances against their ranges, inside and outside the
    narrows, and the deformations and re-forming of :meth:`FormationCore.shape_report`."""
    d = pair_distances(path[:, :, 0], path[:, :, 1])
    lo, hi = core.pair_ranges
    excess = np.abs(range_error(d, lo, hi))
    in_range = excess == 0.0
    names = PAIR_NAMES
    report = core.shape_report(path)
    narrows, width = report.pop("narrows"), report.pop("passage_width_px")
    return {
        "pair_distance_px": {n: [float(v) for v in d[:, k]] for k, n in enumerate(names)},
        "pair_range_px": {n: [float(lo[k]), float(hi[k])] for k, n in enumerate(names)},
        "pair_mean_range_error_px": {n: float(excess[:, k].mean()) for k, n in enumerate(names)},
        "pair_fraction_in_range": {n: float(in_range[:, k].mean()) for k, n in enumerate(names)},
        "fraction_steps_all_pairs_in_range": float(in_range.all(axis=1).mean()),
        "min_inter_vessel_distance_px": float(d.min()),
        "narrows": narrows_metrics(d, narrows, width, float(hi[2])),
        "reform": report,
    }


def narrows_metrics(
    d: NDArray[np.float64], inside: NDArray[np.bool_], width: NDArray[np.float64], threshold: float
) -> dict[str, Any]:
    """Pair distances inside vs outside narrow water (:func:`usvnav.envs.shape.in_narrows`: the open water across
    the leader's track narrower than D3 max, ``threshold``), per pose ``inside`` and ``width``."""

    def span(sel: NDArray[np.bool_]) -> dict[str, list[float] | None]:
        return {
            n: [float(d[sel, k].min()), float(d[sel, k].max())] if sel.any() else None for k, n in enumerate(PAIR_NAMES)
        }

    return {
        "threshold_px": threshold,
        "passage_width_px": [float(w) for w in width],
        "inside": [bool(v) for v in inside],
        "steps_inside": int(inside.sum()),
        "pair_min_max_inside_px": span(inside),
        "pair_min_max_outside_px": span(~inside),
    }


def joint_action_rows(actions: NDArray[Any], turns_deg: NDArray[np.float64] | None = None) -> list[dict[str, Any]]:
    """The paper's Table 3: per step, the joint action (0-based, and the paper's 1-based number) and the three
    heading changes in degrees. A continuous joint action has no number (None) and its turns are ``turns_deg``
    (steps, 3)."""
    rows = []
    if np.ndim(actions) == 2:
        assert turns_deg is not None
        for t, per in enumerate(turns_deg):
            rows.append(
                {
                    "step": t + 1,
                    "joint_action": None,
                    "paper_index": None,
                    **{f"{n}_deg": float(v) for n, v in zip(VESSEL_NAMES, per)},
                }
            )
        return rows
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


def _turns_deg(ro: Rollout) -> NDArray[np.float64]:
    """(steps, vessels) heading changes of a rollout (deg), read from its path."""
    turns: NDArray[np.float64] = np.degrees(wrap_angle(np.diff(ro.path[:, :, 2], axis=0)))
    return turns


def _single_extra(core: BatchedCore, ro: Rollout, metrics: dict[str, Any]) -> None:
    if np.ndim(ro.actions) == 2:  # a continuous action: the turns sailed
        metrics["heading_changes_deg"] = [float(v) for v in _turns_deg(ro)[:, 0]]
    else:
        metrics["heading_changes_deg"] = [float(SINGLE_ACTIONS_DEG[a]) for a in ro.actions]


def _formation_extra(core: BatchedCore, ro: Rollout, metrics: dict[str, Any]) -> None:
    assert isinstance(core, FormationCore)
    grid = core.grid
    metrics["vessels"] = {name: path_metrics(grid, ro.path[:, k]) for k, name in enumerate(VESSEL_NAMES)}
    # Clearance of the formation = of its closest vessel (the path length stays the leader's, as in the paper).
    metrics["min_clearance_px"] = min(m["min_clearance_px"] for m in metrics["vessels"].values())
    metrics["min_clearance_m"] = metrics["min_clearance_px"] * grid.metres_per_px
    metrics.update(formation_metrics(ro.path, core))
    metrics["joint_actions"] = joint_action_rows(ro.actions, _turns_deg(ro))


TASK_METRICS: dict[str, Callable[[BatchedCore, Rollout, dict[str, Any]], None]] = {
    "single": _single_extra,
    "formation": _formation_extra,
}
"""Per task (``core.kind``), what its rollout adds to the leader's path metrics."""


def rollout_metrics(core: BatchedCore, ro: Rollout) -> dict[str, Any]:
    """The ``metrics`` object of an eval JSON: the first vessel's path metrics, whether the rollout solves the
    task, and what the task adds."""
    metrics = path_metrics(core.grid, ro.path[:, 0])
    metrics["solved"] = core.solves(ro.success, ro.path)
    TASK_METRICS[core.kind](core, ro, metrics)
    return metrics


def add_sea(result: dict[str, Any], core: BatchedCore, ro: Rollout) -> None:
    """What a rollout with a vessel model or a current adds to its eval JSON: per vessel ``time_s`` (s at each
    pose) and ``current_mps`` ((east, north) m/s at each pose), the sailed ground ``track``; in ``metrics``
    ``arrival_time_s`` (when the track entered the goal area, to a track segment; None without arrival; the
    rollout starts at time 0), ``step_s`` and
    ``energy`` (as RobustFieldAutonomyLab's anchor reports it: the sum over steps of the turn and speed commands,
    each as a fraction of its limit; the speed command is always 1 here); ``sea`` names the vessel, current and
    wind."""
    cfg = core.config
    step_s = float(core.step_s)  # type: ignore[attr-defined]
    t = np.arange(ro.steps + 1) * step_s
    current = core.current  # type: ignore[attr-defined]
    v = result["vessels"][0]
    v["time_s"] = [float(x) for x in t]
    if current is not None:
        u, w = current.velocity(ro.path[:, 0, 0], ro.path[:, 0, 1], t)
        v["current_mps"] = [
            [float(a), float(b)] for a, b in zip(np.broadcast_to(u, t.shape), np.broadcast_to(w, t.shape))
        ]
    if ro.track is not None:
        v["track"] = [[float(a), float(b)] for a, b in ro.track]
    turns = np.abs(np.asarray(result["metrics"].get("heading_changes_deg", []), np.float64))
    m = result["metrics"]
    m["step_s"] = step_s
    m["arrival_time_s"] = float(core.arrival_s[0]) if ro.success else None  # type: ignore[attr-defined]
    m["energy"] = float((turns / cfg.max_turn_deg).sum() + ro.steps)
    result["sea"] = {"vessel": cfg.vessel, "current": cfg.current, "wind": cfg.wind}
