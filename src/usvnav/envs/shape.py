"""Whether a formation keeps its shape, loses it where it must, and regains it (paper Figs. 14, 16, 17).

A rollout's path is ``(T + 1, 3, 3)``: per pose, per vessel, ``(x, y, phi)``. The formation is *in shape* at a pose
when all three pair distances lie in their ranges D1, D2, D3. The leader is *in the narrows* when the open water
across its track (abeam to port plus starboard) is narrower than D3 max: where the nominal triangle cannot pass
without shrinking (the Portsmouth entrance of Fig. 16). The flexible shape's claims are read off these: it
deforms (leaves its ranges) only with a cause (the narrows, or land between two of its vessels), comes back
within :data:`REFORM_STEPS` steps once the cause is behind it, arrives in shape, and never spreads further than
:data:`MAX_SPREAD` x D3 max.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.maps.geometry import CollisionRaster

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

PAIRS = ((0, 1), (0, 2), (1, 2))
"""The vessels of each pair: (leader, f1) -> D1, (leader, f2) -> D2, (f1, f2) -> D3."""
REFORM_STEPS = 5
"""A deformation re-forms when all pairs are back in range within this many steps of its cause being behind."""
MAX_SPREAD = 2.0
"""No pair of a formation that keeps together is ever further apart than this many times D3 max."""
NARROWS_CAP = 2.0
"""The passage width across the leader's track is read up to this many times D3 max each side."""


def pair_distances(x: FloatArray, y: FloatArray) -> FloatArray:
    """(..., 3) distances d(leader, f1), d(leader, f2), d(f1, f2) of positions ``x``, ``y`` of shape (..., 3)."""
    return np.stack([np.hypot(x[..., i] - x[..., j], y[..., i] - y[..., j]) for i, j in PAIRS], axis=-1)


def range_error(d: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """Signed distance (px) of each pair distance ``d`` (..., 3) outside its range: negative below ``lo``, positive
    above ``hi``, 0 inside."""
    result: FloatArray = d - np.clip(d, lo, hi)
    return result


def passage_width(
    raster: CollisionRaster, x: FloatArray, y: FloatArray, phi: FloatArray, cap: float, exact: bool = False
) -> FloatArray:
    """Width (px) of open water across a track: the range to land abeam to port plus to starboard, each capped at
    ``cap``; by the range sensor's sphere tracing (at most 2 px short, the metrics' reading) or, ``exact``, by the
    compiled exact caster (the shield's)."""
    ranges = raster.exact_ray_ranges if exact else raster.ray_ranges
    port = ranges(x, y, phi + np.pi / 2, cap)
    starboard = ranges(x, y, phi - np.pi / 2, cap)
    result: FloatArray = port + starboard
    return result


def in_narrows(raster: CollisionRaster, path: FloatArray, d3_max: float) -> tuple[BoolArray, FloatArray]:
    """Per pose, whether the leader is in the narrows, and the passage width across its track."""
    width = passage_width(raster, path[:, 0, 0], path[:, 0, 1], path[:, 0, 2], cap=NARROWS_CAP * d3_max)
    return width < d3_max, width


def land_between(raster: CollisionRaster, path: FloatArray) -> BoolArray:
    """Per pose, whether the straight segment joining some pair of vessels touches land (exact test)."""
    x, y = path[:, :, 0], path[:, :, 1]
    a, b = np.array([p[0] for p in PAIRS]), np.array([p[1] for p in PAIRS])
    between = raster.segment_blocked(x[:, a].ravel(), y[:, a].ravel(), x[:, b].ravel(), y[:, b].ravel())
    return np.asarray(np.asarray(between).reshape(-1, len(PAIRS)).any(axis=1), bool)


def reform_report(
    path: FloatArray, lo: FloatArray, hi: FloatArray, narrows: BoolArray, blocked: BoolArray
) -> dict[str, Any]:
    """Whether the formation comes back after it deforms (``narrows``, ``blocked``: :func:`in_narrows`,
    :func:`land_between` per pose; ``lo``, ``hi``: the pair ranges).

    A *deformation* is a maximal run of poses out of shape. Its *cause* at a pose is the narrows, or land between
    two vessels; the cause is *behind* after the last pose of the run at which one holds (a run without a cause
    counts from its start). It *re-forms* when the formation is in shape within :data:`REFORM_STEPS` steps of that
    (never, if the run lasts to the end). Its ``cause`` label says "narrows" if the leader is in the narrows at
    any of its poses, else "land between vessels" if that holds at one, else "none"; ``land_between`` whether
    land lies between two vessels at any of its poses (a split round an obstacle, inside the narrows too).
    ``re_formed``: every deformation re-forms and the formation arrives in shape; ``keeps_together``: no pair ever
    further apart than :data:`MAX_SPREAD` x D3 max."""
    d = pair_distances(path[:, :, 0], path[:, :, 1])
    shape: BoolArray = np.asarray((range_error(d, lo, hi) == 0.0).all(axis=1), bool)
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
        split = bool(blocked[t0 : t1 + 1].any())  # land between two vessels somewhere in it, narrows or not
        events.append(
            {"start": t0, "end": t1, "cause": cause, "land_between": split, "steps_to_reform": reform_steps[-1]}
        )
    outside = ~narrows
    spread = float(d.max())
    return {
        "deformations": events,
        "arrives_in_shape": bool(shape[-1]),
        "fraction_in_shape_outside_narrows": float(shape[outside].mean()) if outside.any() else None,
        "max_pair_distance_px": spread,
        "keeps_together": spread <= MAX_SPREAD * float(hi[2]),
        "re_formed": bool(shape[-1]) and all(k is not None and k <= REFORM_STEPS for k in reform_steps),
    }
