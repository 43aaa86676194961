"""The generalist's shield: which of the 13 heading changes start a few clear moves (the exact lookahead of
:meth:`usvnav.maps.geometry.CollisionRaster.sense`), and whether a start can be sailed at all."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.single import SINGLE_ACTIONS_RAD
from usvnav.maps.geometry import CollisionRaster
from usvnav.maps.margin import ScaledRaster

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def sailable(
    raster: CollisionRaster | ScaledRaster, x: FloatArray, y: FloatArray, phi: FloatArray, speed: FloatArray, depth: int
) -> NDArray[np.bool_]:
    """(M,) whether some sequence of ``depth`` moves (the 13 heading changes, ``speed`` px each) from each pose
    stays clear of land (exact; see :meth:`CollisionRaster.sense`)."""
    _, keep, _ = raster.sense(x, y, phi, speed, np.empty(0), 0.0, SINGLE_ACTIONS_RAD, depth)
    return np.asarray(keep.any(axis=1), np.bool_)


def shield_moves(
    raster: CollisionRaster | ScaledRaster,
    x: FloatArray,
    y: FloatArray,
    phi: FloatArray,
    speed: FloatArray,
    depth: int,
    reach: FloatArray,
    keep: NDArray[np.bool_] | None,
    margin_keep: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """(M, 13) the shield's mask: the heading changes that start ``depth`` clear moves against grown land
    (``margin_keep``, where a vessel has any), else against the land itself (``keep``, both from
    :meth:`CollisionRaster.sense` at ``depth``; None: computed here for the vessels that need it), at the
    longest lookahead up to ``depth`` that leaves a vessel some move; where not even one move is clear, the
    moves reaching farthest (``reach``)."""
    none = np.empty(0)

    def plain(rows: NDArray[np.intp], d: int) -> tuple[NDArray[np.bool_], FloatArray]:
        return raster.sense(x[rows], y[rows], phi[rows], speed[rows], none, 0.0, SINGLE_ACTIONS_RAD, d)[1:]

    reach = reach.copy()
    if margin_keep is None:
        assert keep is not None
        allowed = keep.copy()
    else:
        allowed = margin_keep.copy()
        stuck = np.flatnonzero(~allowed.any(axis=1))
        if stuck.size:
            allowed[stuck], reach[stuck] = (keep[stuck], reach[stuck]) if keep is not None else plain(stuck, depth)
    for d in range(depth - 1, 0, -1):  # shorter lookaheads for the vessels still without a move
        stuck = np.flatnonzero(~allowed.any(axis=1))
        if stuck.size == 0:
            return allowed
        if d == 1:  # one move: clear iff its range exceeds the step (reach is capped above it)
            allowed[stuck] = reach[stuck] > speed[stuck, None]
        else:
            allowed[stuck], reach[stuck] = plain(stuck, d)
    blocked = ~allowed.any(axis=1)
    allowed[blocked] = reach[blocked] >= reach[blocked].max(axis=1, keepdims=True)
    return allowed
