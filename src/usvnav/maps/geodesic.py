"""Fast-marching geodesic distances to a goal area through water (scikit-fmm): the distance-to-go behind the
formation's progress term, exploring starts and guidance features, and the optimum every planned or learned path
is compared with."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from usvnav.maps.grid import MapError, OccupancyGrid, Scenario


def blocked_with_margin(grid: OccupancyGrid, margin: int) -> NDArray[np.bool_]:
    """Land (and off-map) grown by ``margin`` px: a square maximum filter, the map edge counting as land."""
    if margin <= 0:
        return grid.occ
    size = 2 * margin + 1
    return ndimage.maximum_filter(grid.occ.astype(np.uint8), size=size, mode="constant", cval=1) > 0


def geodesic_field(grid: OccupancyGrid, scenario: Scenario, margin: int = 0) -> np.ma.MaskedArray:
    """Fast-marching distance (px) from the goal area to every cell centre through water (masked elsewhere)."""
    import skfmm

    gx, gy = scenario.goal
    h = scenario.goal_half
    yy, xx = np.mgrid[0 : grid.height, 0 : grid.width] + 0.5
    phi = np.maximum(np.abs(xx - gx), np.abs(yy - gy)) - h  # < 0 inside the goal square
    blocked = blocked_with_margin(grid, margin)
    if (phi < 0)[~blocked].size == 0 or not (phi < 0)[~blocked].any():
        raise MapError(f"goal area around ({gx:g}, {gy:g}) has no water outside the {margin} px margin")
    return np.ma.asarray(skfmm.distance(np.ma.MaskedArray(phi, blocked), dx=1.0))


def geodesic_lookup(grid: OccupancyGrid, scenario: Scenario, margin: int = 2) -> NDArray[np.float32]:
    """(H, W) geodesic distance (px) to the goal area for every cell, defined everywhere: 0 inside the goal area,
    land (and water the march cannot reach) given the value of the nearest reached water cell. The table behind
    the formation's ``progress`` reward term."""
    d = geodesic_field(grid, scenario, margin)
    values = np.asarray(d.filled(np.nan), np.float64)
    bad = ~np.isfinite(values)
    if bad.all():
        raise MapError("the fast-marching field reaches no water cell")
    if bad.any():
        idx = ndimage.distance_transform_edt(bad, return_distances=False, return_indices=True)
        values = values[tuple(idx)]
    return np.maximum(values, 0.0).astype(np.float32)


def cell_values(table: NDArray[np.floating], x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """The values of a per-cell table (H, W) under world points (px; beyond the map: the nearest edge cell), as
    float64: the geodesic and its descent direction read at vessels' positions."""
    h, w = table.shape
    ix = np.clip(np.floor(x).astype(np.intp), 0, w - 1)
    iy = np.clip(np.floor(y).astype(np.intp), 0, h - 1)
    result: NDArray[np.float64] = table[iy, ix].astype(np.float64)
    return result
