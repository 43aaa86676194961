"""Seeded irregular obstacle maps and the named paper maps (paper Figs. 10, 12, 14).

Obstacles are star-shaped blobs whose radius is a random low-order Fourier series of the bearing,
``r(theta) = R * (1 + sum_k a_k cos(k theta + p_k))``, k = 2..6, with amplitudes decaying in k: smooth, irregular
outlines like the paper's black areas, never circles or boxes. Everything is drawn from
``numpy.random.default_rng(seed)``, so a (spec, seed) pair always gives the same map.

Every generated map is checked: the start and the goal area must be connected by water that keeps the safety
margin (10 px, half the paper's 21 px safety square) from land and from the map edge; otherwise
:class:`~usvnav.maps.grid.MapError` is raised, never a silent map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from usvnav.maps.geometry import EPS, reachable_mask
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario

SAFETY_MARGIN_PX = 10
"""Half-size of the paper's 21 x 21 px safety square; generated maps keep this much water along the route."""

PAPER_SIZE = 500
PAPER_SCENARIO = Scenario(start=(40.0, 460.0, -math.pi / 4), goal=(460.0, 40.0), goal_half=20.0)
"""Start top-left heading south-east, goal area (40 x 40 px) bottom-right, as in the paper's figures."""


def blob_mask(
    width: int, height: int, cx: float, cy: float, radius: float, rng: np.random.Generator, roughness: float = 0.22
) -> NDArray[np.bool_]:
    """Cells (``[iy, ix]``) whose centre lies inside one irregular blob."""
    n_harm = np.arange(2, 7)
    amps = rng.uniform(0.3, 1.0, n_harm.size) * roughness / n_harm**0.7
    phases = rng.uniform(0.0, 2.0 * math.pi, n_harm.size)
    stretch = rng.uniform(0.75, 1.25)
    rot = rng.uniform(0.0, math.pi)
    reach = radius * (1.0 + amps.sum()) * max(stretch, 1.0 / stretch) + 2.0
    x_lo, x_hi = max(int(cx - reach), 0), min(int(cx + reach) + 1, width)
    y_lo, y_hi = max(int(cy - reach), 0), min(int(cy + reach) + 1, height)
    mask = np.zeros((height, width), np.bool_)
    if x_lo >= x_hi or y_lo >= y_hi:
        return mask
    yy, xx = np.mgrid[y_lo:y_hi, x_lo:x_hi]
    dx = xx + 0.5 - cx
    dy = yy + 0.5 - cy
    # Rotate, then squash one axis: an elongated, wavy outline.
    u = (dx * math.cos(rot) + dy * math.sin(rot)) / stretch
    w = (-dx * math.sin(rot) + dy * math.cos(rot)) * stretch
    rho = np.hypot(u, w)
    theta = np.arctan2(w, u)
    r = radius * (1.0 + (amps[:, None, None] * np.cos(n_harm[:, None, None] * theta + phases[:, None, None])).sum(0))
    mask[y_lo:y_hi, x_lo:x_hi] = rho < np.maximum(r, 0.3 * radius)
    return mask


@dataclass(frozen=True)
class MapSpec:
    """A recipe for a generated map: blobs ``(cx, cy, radius)`` in px on a ``size`` x ``size`` grid."""

    name: str
    description: str
    blobs: tuple[tuple[float, float, float], ...]
    seed: int
    size: int = PAPER_SIZE
    scenario: Scenario = PAPER_SCENARIO


def _dense_blobs() -> tuple[tuple[float, float, float], ...]:
    # A jittered 4 x 4 lattice (corners near start and goal left open): many obstacles, gaps of 25-45 px.
    rng = np.random.default_rng(1234)
    blobs = []
    for i in range(4):
        for j in range(4):
            if (i, j) in ((0, 3), (3, 0)):
                continue
            cx = 95 + i * 103 + rng.uniform(-12, 12)
            cy = 95 + j * 103 + rng.uniform(-12, 12)
            blobs.append((round(cx, 1), round(cy, 1), round(rng.uniform(30, 36), 1)))
    return tuple(blobs)


NAMED_MAPS: dict[str, MapSpec] = {
    spec.name: spec
    for spec in (
        MapSpec("empty", "open water, no obstacle", (), seed=0),
        MapSpec("simple", "one large irregular obstacle across the diagonal (Fig. 10a, 12a)", ((250, 250, 95),), 7),
        MapSpec(
            "intermediate",
            "three irregular obstacles (Fig. 10b, 12b)",
            ((165, 335, 60), (335, 320, 62), (260, 150, 66)),
            seed=11,
        ),
        MapSpec(
            "complex",
            "five irregular obstacles (Fig. 10c-d, 12c)",
            ((140, 340, 48), (290, 385, 44), (250, 245, 58), (395, 250, 46), (185, 120, 50)),
            seed=5,
        ),
        MapSpec("dense", "fourteen obstacles with tight gaps (Fig. 12d, 14d)", _dense_blobs(), seed=3),
    )
}
"""The shipped synthetic maps, 500 x 500 px, start top-left and goal area bottom-right."""

DEFAULT_MAP = "complex"


def build_from_spec(spec: MapSpec) -> OccupancyGrid:
    """Rasterise a :class:`MapSpec` and check its scenario (raises :class:`MapError` if unreachable)."""
    rng = np.random.default_rng(spec.seed)
    occ = np.zeros((spec.size, spec.size), np.bool_)
    for cx, cy, r in spec.blobs:
        occ |= blob_mask(spec.size, spec.size, cx, cy, r, rng)
    grid = OccupancyGrid(occ, spec.name, spec.scenario)
    check_scenario(grid, spec.scenario, margin=SAFETY_MARGIN_PX)
    return grid


def random_map(
    n_obstacles: int,
    seed: int,
    size: int = PAPER_SIZE,
    radius_range: tuple[float, float] = (30.0, 70.0),
    scenario: Scenario | None = None,
    name: str | None = None,
) -> OccupancyGrid:
    """A seeded map of ``n_obstacles`` irregular blobs, kept clear of the start and the goal area.

    Raises :class:`MapError` if the obstacles cut the start off from the goal area (with the safety margin).
    """
    if n_obstacles < 0:
        raise MapError(f"n_obstacles must be >= 0, got {n_obstacles}")
    if size < 50:
        raise MapError(f"size must be at least 50 px, got {size}")
    scale = size / PAPER_SIZE
    if scenario is None:
        sx, sy, sphi = PAPER_SCENARIO.start
        gx, gy = PAPER_SCENARIO.goal
        scenario = Scenario((sx * scale, sy * scale, sphi), (gx * scale, gy * scale), PAPER_SCENARIO.goal_half * scale)
    rng = np.random.default_rng(seed)
    occ = np.zeros((size, size), np.bool_)
    r_lo, r_hi = (r * scale for r in radius_range)
    keep_clear = [(scenario.start[0], scenario.start[1]), scenario.goal]
    for _ in range(n_obstacles):
        for _attempt in range(100):
            r = rng.uniform(r_lo, r_hi)
            cx, cy = rng.uniform(r, size - r, 2)
            if all(math.hypot(cx - px, cy - py) > 1.6 * r + 25 * scale for px, py in keep_clear):
                break
        occ |= blob_mask(size, size, cx, cy, r, rng)
    grid = OccupancyGrid(occ, name or f"random-{n_obstacles}-{seed}", scenario)
    check_scenario(grid, scenario, margin=SAFETY_MARGIN_PX)
    return grid


def _touches_land(grid: OccupancyGrid, x: float, y: float) -> bool:
    """Whether the point lies in a closed obstacle square or on the map's edge (the collision test's semantics:
    squares grown by ``EPS``), so a vessel there collides on any move."""
    return any(grid.is_obstacle(px, py) for px in (x - EPS, x + EPS) for py in (y - EPS, y + EPS))


def check_scenario(grid: OccupancyGrid, scenario: Scenario, margin: int = 0) -> None:
    """Raise :class:`MapError` unless start and goal are on water and the goal area is reachable from the start.

    Reachability is 4-connectivity of water cells; with ``margin`` > 0, of the water cells at least ``margin``
    cells away from land and the map edge.
    """
    x, y, phi = scenario.start
    gx, gy = scenario.goal
    h = scenario.goal_half
    for label, v in (("start x", x), ("start y", y), ("start heading", phi), ("goal x", gx), ("goal y", gy)):
        if not math.isfinite(v):
            raise MapError(f"{label} must be a finite number, got {v}")
    if not (math.isfinite(h) and h > 0):
        raise MapError(f"goal area half-size must be a positive number, got {h}")
    if 2 * h >= min(grid.width, grid.height):
        raise MapError(f"goal area half-size {h:g} px is too large for the {grid.width} x {grid.height} px map")
    if not (0 <= x < grid.width and 0 <= y < grid.height):
        raise MapError(f"start ({x:g}, {y:g}) is off the {grid.width} x {grid.height} px map")
    if not (0 <= gx < grid.width and 0 <= gy < grid.height):
        raise MapError(f"goal ({gx:g}, {gy:g}) is off the {grid.width} x {grid.height} px map")
    if _touches_land(grid, x, y):
        raise MapError(
            f"start ({x:g}, {y:g}) is on land or touches land or the map edge in map {grid.name!r} (every move "
            "from it collides); start in open water"
        )
    if grid.is_obstacle(gx, gy):
        raise MapError(f"goal ({gx:g}, {gy:g}) is on land/obstacle in map {grid.name!r}")
    labels, navigable = reachable_mask(grid.occ, margin)
    sx_i, sy_i = int(x), int(y)
    if not navigable[sy_i, sx_i]:
        raise MapError(f"start ({x:g}, {y:g}) is within {margin} px of land or the map edge in map {grid.name!r}")
    start_label = labels[sy_i, sx_i]
    y0, y1 = max(int(math.floor(gy - h)), 0), min(int(math.floor(gy + h)) + 1, grid.height)
    x0, x1 = max(int(math.floor(gx - h)), 0), min(int(math.floor(gx + h)) + 1, grid.width)
    if not (labels[y0:y1, x0:x1] == start_label).any():
        extra = f" keeping {margin} px from land" if margin else ""
        raise MapError(f"goal ({gx:g}, {gy:g}) is unreachable from start ({x:g}, {y:g}){extra} in map {grid.name!r}")


_CACHE: dict[str, OccupancyGrid] = {}


def named_map(name: str) -> OccupancyGrid:
    """One of :data:`NAMED_MAPS` (cached; the grid is read-only)."""
    if name not in NAMED_MAPS:
        raise MapError(f"unknown map {name!r}; known maps: {', '.join(NAMED_MAPS)}")
    if name not in _CACHE:
        _CACHE[name] = build_from_spec(NAMED_MAPS[name])
    return _CACHE[name]
