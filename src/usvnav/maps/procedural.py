"""Procedurally generated maps for training a planner that must work on maps it has never seen.

Six families (:func:`generated_map`; the first five drawn from a seed, ``ria`` asked for by name):

* ``open``: open water with at most a few small islands;
* ``blobs``: the paper's irregular obstacles at random counts, sizes and densities;
* ``coast``: a coastline from smooth random noise: headlands, bays, islands and inlets;
* ``harbour``: a bay closed off by a land barrier with one or two narrow entrances (Portsmouth or Poole in
  miniature: bay -> entrance -> harbour), a coast and islands;
* ``channel``: a winding channel between two shores, with islands in it;
* ``ria``: a drowned river valley (Falmouth, Plymouth, Milford Haven): open sea along one side, two or three
  winding estuaries narrowing inland, creeks branching off them that narrow to dead ends (a few px), some of
  them pointing at a goal the estuary reaches only the long way round.

Every map keeps only the water connected to its largest basin that a vessel can use (a 2 px margin from land):
inlets a vessel could never leave or reach become land, so any two water cells of a map that are at least
``MARGIN_PX`` clear of land are joined through navigable water (tested).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from usvnav.maps.generate import blob_mask
from usvnav.maps.geometry import reachable_mask
from usvnav.maps.grid import MapError, OccupancyGrid

FAMILIES = ("open", "blobs", "coast", "harbour", "channel", "ria")
SEEDED_FAMILIES = FAMILIES[:5]
"""The families a seed draws from when none is asked for (``ria`` came later: drawing it too would have changed
the map of every seed, and with them every trained generalist's maps and the bench's)."""
MARGIN_PX = 2
"""Clearance (px) from land of the water a vessel is taken to use when maps are made connected."""
MIN_WATER = 0.3
"""Least fraction of water cells a generated map keeps (a draw below it is redrawn)."""


def generated_map(seed: int, family: str | None = None, size: int = 256) -> OccupancyGrid:
    """The map of ``seed`` (family drawn from the seed too unless given), ``size`` x ``size`` px, its water
    connected (see the module docstring). Deterministic: the same arguments give the same map."""
    if family is not None and family not in FAMILIES:
        raise MapError(f"unknown map family {family!r}; known: {', '.join(FAMILIES)}")
    if isinstance(size, bool) or not isinstance(size, int) or not 64 <= size <= 4096:
        raise MapError(f"generated maps are 64 to 4096 px a side, got {size!r}")
    rng = np.random.default_rng([seed, size])
    fam = family or SEEDED_FAMILIES[int(rng.integers(len(SEEDED_FAMILIES)))]
    for _ in range(20):
        occ = connected_water(_DRAW[fam](size, rng))
        if (~occ).mean() >= MIN_WATER:
            return OccupancyGrid(occ, f"gen-{fam}-{seed}")
    raise MapError(f"no {fam} map of {size} px with enough connected water from seed {seed}")  # pragma: no cover


def connected_water(occ: NDArray[np.bool_], margin: int = MARGIN_PX) -> NDArray[np.bool_]:
    """``occ`` with every water cell outside the largest basin navigable at ``margin`` px turned to land (the
    basin grown back by the margin, so its shore stays where it was). Filling a pocket can narrow a passage of
    the basin below the margin and split it, so this repeats until one basin is left."""
    occ = np.asarray(occ, np.bool_)
    for _ in range(50):
        labels, _ = reachable_mask(occ, margin)
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        if sizes.max() == 0:
            return np.ones_like(occ)
        if (sizes > 0).sum() == 1:
            return occ
        basin = labels == int(sizes.argmax())
        grown = ndimage.binary_dilation(basin, iterations=margin) if margin else basin
        occ = occ | ~grown
    raise MapError("could not reduce the map to one navigable basin")  # pragma: no cover


def _smooth_noise(size: int, rng: np.random.Generator, n_waves: int = 14, min_wavelength: float = 0.15) -> NDArray:
    """A smooth random field on the grid: a sum of plane waves of random direction, wavelength and phase."""
    yy, xx = (np.mgrid[0:size, 0:size] + 0.5) / size
    field = np.zeros((size, size))
    for _ in range(n_waves):
        theta = rng.uniform(0, 2 * math.pi)
        wavelength = rng.uniform(min_wavelength, 1.2)
        amp = wavelength**1.2  # long waves dominate: large landforms with smaller wiggles
        field += amp * np.cos(
            2 * math.pi * (xx * math.cos(theta) + yy * math.sin(theta)) / wavelength + rng.uniform(0, 6.3)
        )
    return field / np.abs(field).max()


def _islands(size: int, rng: np.random.Generator, n: int, r_lo: float, r_hi: float) -> NDArray[np.bool_]:
    occ = np.zeros((size, size), bool)
    for _ in range(n):
        r = rng.uniform(r_lo, r_hi) * size
        cx, cy = rng.uniform(0, size, 2)
        occ |= blob_mask(size, size, cx, cy, r, rng)
    return occ


def _open(size: int, rng: np.random.Generator) -> NDArray[np.bool_]:
    return _islands(size, rng, int(rng.integers(0, 4)), 0.01, 0.05)


def _blobs(size: int, rng: np.random.Generator) -> NDArray[np.bool_]:
    n = int(rng.integers(2, 17))
    r_hi = rng.uniform(0.06, 0.16)
    return _islands(size, rng, n, 0.3 * r_hi, r_hi)


def _coast(size: int, rng: np.random.Generator) -> NDArray[np.bool_]:
    yy, xx = (np.mgrid[0:size, 0:size] + 0.5) / size
    theta = rng.uniform(0, 2 * math.pi)
    ramp = xx * math.cos(theta) + yy * math.sin(theta)  # land rises towards one side of the map
    field = _smooth_noise(size, rng) + rng.uniform(0.8, 2.0) * (ramp - ramp.mean())
    land = field > np.quantile(field, 1.0 - rng.uniform(0.2, 0.5))
    return land | _islands(size, rng, int(rng.integers(0, 6)), 0.01, 0.04)


def _harbour(size: int, rng: np.random.Generator) -> NDArray[np.bool_]:
    yy, xx = (np.mgrid[0:size, 0:size] + 0.5) / size
    theta = rng.uniform(0, 2 * math.pi)
    u = xx * math.cos(theta) + yy * math.sin(theta)  # across the barrier
    v = -xx * math.sin(theta) + yy * math.cos(theta)  # along it
    wiggle = 0.04 * _smooth_noise(size, rng, n_waves=6, min_wavelength=0.3)
    centre = np.quantile(u, rng.uniform(0.35, 0.65))
    half_width = rng.uniform(0.02, 0.07)
    barrier = np.abs(u - centre - wiggle) < half_width
    for _ in range(int(rng.integers(1, 3))):  # the entrances: gaps of a few vessel widths
        along = rng.uniform(v.min() + 0.15, v.max() - 0.15)
        barrier &= np.abs(v - along) > rng.uniform(6.0, 18.0) / size
    # A coast on the harbour side, shallows and islands on both.
    inner = u - centre > 0 if rng.random() < 0.5 else u - centre < 0
    shore = inner & (_smooth_noise(size, rng) + 2.5 * np.abs(u - centre) > rng.uniform(1.0, 1.8))
    return barrier | shore | _islands(size, rng, int(rng.integers(0, 5)), 0.01, 0.04)


def _channel(size: int, rng: np.random.Generator) -> NDArray[np.bool_]:
    yy, xx = (np.mgrid[0:size, 0:size] + 0.5) / size
    theta = rng.uniform(0, 2 * math.pi)
    u = xx * math.cos(theta) + yy * math.sin(theta)
    v = -xx * math.sin(theta) + yy * math.cos(theta)
    centre = (
        u.mean()
        + 0.12 * _smooth_noise(size, rng, n_waves=5, min_wavelength=0.4)
        + 0.1 * np.sin(2 * math.pi * v * rng.uniform(0.5, 2.0) + rng.uniform(0, 6.3))
    )
    half_width = rng.uniform(0.06, 0.2) + 0.02 * _smooth_noise(size, rng, n_waves=6)
    banks = np.abs(u - centre) > half_width
    return banks | _islands(size, rng, int(rng.integers(0, 4)), 0.01, 0.03)


def _paint_segment(
    water: NDArray[np.bool_], a: tuple[float, float], b: tuple[float, float], r0: float, r1: float
) -> None:
    """Mark as water the cells whose centre lies within the radius (``r0`` at ``a`` to ``r1`` at ``b``, linear)
    of the segment ``a``-``b`` (a tapered capsule)."""
    h, w = water.shape
    r = max(r0, r1) + 1.0
    x_lo, x_hi = max(0, math.floor(min(a[0], b[0]) - r)), min(w, math.ceil(max(a[0], b[0]) + r))
    y_lo, y_hi = max(0, math.floor(min(a[1], b[1]) - r)), min(h, math.ceil(max(a[1], b[1]) + r))
    if x_lo >= x_hi or y_lo >= y_hi:
        return
    yy, xx = np.mgrid[y_lo:y_hi, x_lo:x_hi] + 0.5
    dx, dy = b[0] - a[0], b[1] - a[1]
    t = np.clip(((xx - a[0]) * dx + (yy - a[1]) * dy) / max(dx * dx + dy * dy, 1e-12), 0.0, 1.0)
    d = np.hypot(xx - (a[0] + t * dx), yy - (a[1] + t * dy))
    water[y_lo:y_hi, x_lo:x_hi] |= d < r0 + t * (r1 - r0)


def _creek(
    water: NDArray[np.bool_], rng: np.random.Generator, start: tuple[float, float], heading: float, length: float,
    radii: tuple[float, float], depth: int,
) -> None:  # fmt: skip
    """Paint a meandering creek of ``length`` px from ``start`` (radius tapering from ``radii[0]`` to
    ``radii[1]``), with side creeks branching off it (two levels deep), each narrowing to a dead end."""
    size = water.shape[0]
    seg = 0.04 * size
    n = max(2, int(length / seg))
    x, y = start
    for k in range(n):
        heading += rng.normal(0.0, math.radians(18))
        x1, y1 = x + seg * math.cos(heading), y + seg * math.sin(heading)
        ra, rb = (radii[0] + (radii[1] - radii[0]) * j / n for j in (k, k + 1))
        _paint_segment(water, (x, y), (x1, y1), ra, rb)
        if depth < 2 and k >= 1 and rng.random() < (0.6 if depth == 0 else 0.3):
            side = 1.0 if rng.random() < 0.5 else -1.0
            turn = side * rng.uniform(math.radians(35), math.radians(95))
            tip = (max(3.0, rb * rng.uniform(0.4, 0.8)), rng.uniform(2.0, 5.0))
            _creek(water, rng, (x1, y1), heading + turn, rng.uniform(0.12, 0.35) * size, tip, depth + 1)
        x, y = x1, y1


def _ria(size: int, rng: np.random.Generator) -> NDArray[np.bool_]:
    yy, xx = (np.mgrid[0:size, 0:size] + 0.5) / size
    theta = rng.uniform(0, 2 * math.pi)  # inland
    u = xx * math.cos(theta) + yy * math.sin(theta)
    sea_edge = np.quantile(u, rng.uniform(0.04, 0.12))
    shore = u + 0.05 * _smooth_noise(size, rng, n_waves=8, min_wavelength=0.2)
    water = shore < sea_edge
    for _ in range(int(rng.integers(2, 4))):  # two or three estuaries, their mouths on the shore
        mouths = np.flatnonzero((np.abs(shore - sea_edge) < 0.01).ravel() & (np.abs(u - u.mean()) < 0.6).ravel())
        if mouths.size == 0:
            break  # pragma: no cover
        y0, x0 = divmod(int(rng.choice(mouths)), size)
        radii = (rng.uniform(0.06, 0.12) * size, rng.uniform(4.0, 10.0))
        _creek(water, rng, (x0 + 0.5, y0 + 0.5), theta + rng.normal(0, 0.35), rng.uniform(0.5, 0.9) * size, radii, 0)
    return ~water | _islands(size, rng, int(rng.integers(0, 3)), 0.01, 0.03)


_DRAW = {"open": _open, "blobs": _blobs, "coast": _coast, "harbour": _harbour, "channel": _channel, "ria": _ria}
