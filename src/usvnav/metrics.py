"""Metrics of a path or a rollout: length, clearance and smoothness per vessel; for formations the pair distances
against their ranges (paper section III-C), inside and outside narrow water, and the per-step joint actions
(the paper's Table 3)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.core import BatchedCore
from usvnav.envs.formation import JOINT_TABLE, VESSEL_ACTIONS_DEG, VESSEL_NAMES, FormationCore, pair_distances
from usvnav.envs.kinematics import wrap_angle
from usvnav.envs.single import SINGLE_ACTIONS_DEG
from usvnav.maps.geometry import CollisionRaster
from usvnav.maps.grid import OccupancyGrid
from usvnav.rollout import Rollout

PAIR_NAMES = ("leader-follower_1", "leader-follower_2", "follower_1-follower_2")


def path_metrics(
    grid: OccupancyGrid, path: NDArray[np.float64], raster: CollisionRaster | None = None
) -> dict[str, Any]:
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
    """Formation metrics from a (T + 1, 3, 3) path: pair distances against their ranges."""
    d = pair_distances(path[:, :, 0], path[:, :, 1])
    lo, hi = core.pair_ranges
    excess = np.maximum(lo - d, 0.0) + np.maximum(d - hi, 0.0)
    in_range = excess == 0.0
    names = PAIR_NAMES
    return {
        "pair_distance_px": {n: [float(v) for v in d[:, k]] for k, n in enumerate(names)},
        "pair_range_px": {n: [float(lo[k]), float(hi[k])] for k, n in enumerate(names)},
        "pair_mean_range_error_px": {n: float(excess[:, k].mean()) for k, n in enumerate(names)},
        "pair_fraction_in_range": {n: float(in_range[:, k].mean()) for k, n in enumerate(names)},
        "fraction_steps_all_pairs_in_range": float(in_range.all(axis=1).mean()),
        "min_inter_vessel_distance_px": float(d.min()),
        "narrows": (narrows := narrows_metrics(path, d, core)),
        "reform": reform_metrics(path, in_range.all(axis=1), np.asarray(narrows["inside"]), core),
    }


def narrows_metrics(path: NDArray[np.float64], d: NDArray[np.float64], core: FormationCore) -> dict[str, Any]:
    """Pair distances inside vs outside narrow water: a step is in the narrows when the open water across the
    leader's track (abeam to port plus starboard) is narrower than the largest allowed pair spread D3 max, i.e.
    where the nominal triangle cannot pass without shrinking (the Portsmouth entrance of Fig. 16)."""
    threshold = float(core.pair_ranges[1].max())
    width = core.passage_width(path[:, 0, 0], path[:, 0, 1], path[:, 0, 2], cap=2 * threshold)
    inside = width < threshold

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


PAIRS = ((0, 1), (0, 2), (1, 2))
"""The vessels of each pair, in :data:`PAIR_NAMES` order."""
REFORM_STEPS = 5
"""A deformation re-forms when all pairs are back in range within this many steps of its cause being behind."""


def reform_metrics(
    path: NDArray[np.float64], shape: NDArray[np.bool_], narrows: NDArray[np.bool_], core: FormationCore
) -> dict[str, Any]:
    """Whether the formation comes back after it deforms. ``shape[t]``: all pairs in range at pose ``t``;
    ``narrows[t]``: the leader in water narrower than the triangle (:func:`narrows_metrics`).

    A *deformation* is a maximal run of poses out of shape. Its *cause* at a pose is the narrows, or land between
    two vessels (the segment joining them touches land: exact test); the cause is *behind* after the last pose of
    the run at which one holds (a run without a cause counts from its start). It *re-forms* when the formation is in
    shape within :data:`REFORM_STEPS` steps of that (never, if the run lasts to the end). ``re_formed``: every
    deformation re-forms and the formation arrives in shape."""
    x, y = path[:, :, 0], path[:, :, 1]
    a, b = np.array([p[0] for p in PAIRS]), np.array([p[1] for p in PAIRS])
    between = core.raster.segment_blocked(x[:, a].ravel(), y[:, a].ravel(), x[:, b].ravel(), y[:, b].ravel())
    blocked = np.asarray(np.asarray(between).reshape(-1, len(PAIRS)).any(axis=1), bool)
    events: list[dict[str, Any]] = []
    reform_steps: list[int | None] = []
    out = np.flatnonzero(~shape)
    for run in np.split(out, np.flatnonzero(np.diff(out) > 1) + 1) if out.size else []:
        t0, t1 = int(run[0]), int(run[-1])
        caused = [t for t in range(t0, t1 + 1) if narrows[t] or blocked[t]]
        behind = caused[-1] + 1 if caused else t0
        back = t1 + 1 if t1 + 1 < shape.size else None
        cause = "none"
        if caused:
            cause = "narrows" if narrows[t0 : t1 + 1].any() else "land between vessels"
        reform_steps.append(None if back is None else back - behind)
        events.append({"start": t0, "end": t1, "cause": cause, "steps_to_reform": reform_steps[-1]})
    outside = ~narrows
    return {
        "deformations": events,
        "arrives_in_shape": bool(shape[-1]),
        "fraction_in_shape_outside_narrows": float(shape[outside].mean()) if outside.any() else None,
        "max_pair_distance_px": float(pair_distances(x, y).max()),
        "re_formed": bool(shape[-1]) and all(k is not None and k <= REFORM_STEPS for k in reform_steps),
    }


def joint_action_rows(actions: NDArray[np.int64]) -> list[dict[str, Any]]:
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


def _single_extra(core: BatchedCore, ro: Rollout, metrics: dict[str, Any]) -> None:
    metrics["heading_changes_deg"] = [float(SINGLE_ACTIONS_DEG[a]) for a in ro.actions]


def _formation_extra(core: BatchedCore, ro: Rollout, metrics: dict[str, Any]) -> None:
    assert isinstance(core, FormationCore)
    grid = core.grid
    metrics["vessels"] = {name: path_metrics(grid, ro.path[:, k], core.raster) for k, name in enumerate(VESSEL_NAMES)}
    # Clearance of the formation = of its closest vessel (the path length stays the leader's, as in the paper).
    metrics["min_clearance_px"] = min(m["min_clearance_px"] for m in metrics["vessels"].values())
    metrics["min_clearance_m"] = metrics["min_clearance_px"] * grid.metres_per_px
    metrics.update(formation_metrics(ro.path, core))
    metrics["joint_actions"] = joint_action_rows(ro.actions)


TASK_METRICS: dict[str, Callable[[BatchedCore, Rollout, dict[str, Any]], None]] = {
    "single": _single_extra,
    "formation": _formation_extra,
}
"""Per task (``core.kind``), what its rollout adds to the leader's path metrics."""


def rollout_metrics(core: BatchedCore, ro: Rollout) -> dict[str, Any]:
    """The ``metrics`` object of an eval JSON: the first vessel's path metrics, whether the rollout solves the
    task, and what the task adds."""
    metrics = path_metrics(core.grid, ro.path[:, 0], core.raster)
    metrics["solved"] = core.solves(ro.success, ro.path)
    TASK_METRICS[core.kind](core, ro, metrics)
    return metrics
