"""How much memory a plan needs, known before it starts: ``usvnav plan`` on a map too large for the machine is
refused in one line with the estimate and the largest map that fits, instead of growing until the kernel kills it.

A plan's memory is the interpreter and its libraries, plus a share per map cell (the planner's fields: distances,
labels, the search's costs) and, with a safety margin, a share per cell of the margin's fine raster
(:func:`usvnav.maps.margin.scale_for` fine cells a px a side, at most :data:`usvnav.maps.margin.MAX_FINE_CELLS`
in all but never fewer than the map's own cells). The shares are peak resident sizes measured on this codebase
(``benchmarks/plan_memory.py`` measures them again and prints the estimate beside each), with a fifth more for
the spread between maps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from usvnav.maps.grid import OccupancyGrid
from usvnav.maps.margin import MAX_FINE_CELLS, SCALE, scale_for_size

BASE_BYTES = 250_000_000
"""The interpreter, numpy, scipy, numba and torch loaded, before any map (measured: 238 MB)."""


@dataclass(frozen=True)
class Shares:
    """Bytes per map cell and per fine cell of the margin raster of one planner (measured peaks)."""

    per_cell: float
    per_fine_cell: float


SHARES = {
    "fmm": Shares(54.0, 85.0),
    "astar": Shares(112.0, 135.0),
    "apf": Shares(64.0, 136.0),
    "rl": Shares(122.0, 50.0),
    "time-optimal": Shares(207.0, 53.0),
}
"""Peak bytes of each planner per map cell (no margin) and per fine cell of the margin raster, measured at
1000 x 1000 px with and without a margin (``benchmarks/plan_memory.py``)."""
SPREAD = 1.2
"""The estimate's allowance for the spread between maps (the measured peaks of 500 px maps lie within 10%)."""
DEFAULT_PLAN_BUDGET_GB = 16.0
"""The memory a plan may use when no budget is given (GB), the default of training's ``--memory-budget`` too."""


class PlanMemoryError(ValueError):
    """A plan whose estimate exceeds its memory budget: one line with the estimate and what fits."""


def plan_memory_estimate(width: int, height: int, method: str, margin: bool) -> dict[str, int]:
    """The bytes a plan by ``method`` needs on a ``width`` x ``height`` px map, by part (``base``, ``planner``,
    ``margin raster``), with or without a safety margin."""
    shares = SHARES[method]
    cells = width * height
    fine = _fine_cells(width, height) if margin else 0
    return {
        "base": BASE_BYTES,
        "planner": int(SPREAD * shares.per_cell * cells),
        "margin raster": int(SPREAD * shares.per_fine_cell * fine),
    }


def _fine_cells(width: int, height: int) -> int:
    k = scale_for_size(width, height)
    return width * height * k * k


def largest_side(method: str, margin: bool, budget_bytes: float) -> int:
    """The largest square map (px a side) whose plan by ``method`` fits ``budget_bytes`` (0: none does). The
    estimate grows with the side except where the margin raster takes fewer fine cells a px (its cells are
    capped): it is searched within each stretch of one scale and the largest side of any stretch is kept."""
    best, lo = 0, 2
    for k in range(SCALE, 0, -1):  # the stretch of sides where the margin raster has k fine cells a px a side
        hi = 100_000 if k == 1 else math.isqrt(MAX_FINE_CELLS // (k * k))
        if hi < lo:
            continue
        fits = lambda side: sum(plan_memory_estimate(side, side, method, margin).values()) <= budget_bytes  # noqa: E731
        if fits(lo):
            a, b = lo, hi
            while a < b:
                mid = (a + b + 1) // 2
                a, b = (mid, b) if fits(mid) else (a, mid - 1)
            best = max(best, a)
        lo = hi + 1
    return best


def check_plan_memory(grid: OccupancyGrid, method: str, clearance_px: float, budget_gb: float) -> dict[str, int]:
    """The estimate of planning on ``grid``; :class:`PlanMemoryError` when it exceeds ``budget_gb`` (before any of
    the plan's arrays exists)."""
    if not (budget_gb > 0 and budget_gb < float("inf")):
        raise PlanMemoryError(f"memory_budget_gb must be a positive number of GB, got {budget_gb!r}")
    margin = clearance_px > 0
    est = plan_memory_estimate(grid.width, grid.height, method, margin)
    total = sum(est.values())
    if total > budget_gb * 1e9:
        parts = ", ".join(f"{k} {v / 1e9:.3g} GB" for k, v in est.items() if v)
        side = largest_side(method, margin, budget_gb * 1e9)
        fits = f"the largest square map that fits is about {side} x {side} px" if side else "no map fits"
        raise PlanMemoryError(
            f"memory_budget_gb: planning {method} on map {grid.name!r} ({grid.width} x {grid.height} px) would need "
            f"about {total / 1e9:.3g} GB ({parts}), over its budget of {budget_gb:g} GB; {fits} "
            f"({method}{' with a margin' if margin else ''}): crop the map, coarsen it, or raise --memory-budget"
        )
    return est
