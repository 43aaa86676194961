"""Current fields: the sea water's velocity over a map, in m/s east and north, at a position (world px) and a time
(s). Knows maps, never vessels or learning.

Directions are nautical: degrees true, clockwise from north. A current's direction is where it flows *to* (the
oceanographic convention of tidal-stream atlases), a wind's where it blows *from* (the meteorological one).

Fields, each built from a spec string by :func:`parse_current` (``usvnav train --current SPEC``):

* ``uniform:SPEED,DIR``: the same velocity everywhere and always.
* ``vortices:N,SEED[,EDGE]``: N Rankine vortices (solid rotation inside the core radius, ``1/r`` outside), the
  current model of RobustFieldAutonomyLab's Distributional_RL_Navigation: centres in the water, core radii of
  3-8% of the map's shorter side, edge speeds 0.5-1 x EDGE m/s (default 1), either sense, all drawn from SEED.
* ``tidal:PEAK,PHASE``: a harbour tidal stream computed from the map (:class:`TidalStream`), its speed in the
  narrowest passage ``PEAK`` m/s at the peak of the flood; ``PHASE`` is ``flood``, ``ebb`` or the hours after
  peak flood at time 0; it reverses with the M2 tide (12.42 h).
* ``file:PATH``: a user's gridded ``u``/``v`` field (:func:`load_gridded`), CSV or NetCDF.

Wind (``wind_drift``) is a leeway drift: a few per cent of the wind speed, downwind, added as a uniform field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage, sparse
from scipy.sparse import linalg as sparse_linalg

from usvnav.maps.grid import MapError, OccupancyGrid

FloatArray = NDArray[np.float64]

M2_PERIOD_S = 12.4206012 * 3600.0
"""Period of the principal lunar semidiurnal tide M2 (s)."""
LEEWAY = 0.03
"""Leeway drift of a small craft as a share of the wind speed (3%: the usual figure of search-and-rescue drift
models for small boats, e.g. Breivik and Allen 2008)."""


class CurrentError(MapError):
    """A current spec, file or field that cannot be used; the message is one line naming the problem."""


def compass_to_vector(speed: float, direction_deg: float) -> tuple[float, float]:
    """(east, north) components of ``speed`` towards ``direction_deg`` (degrees true, clockwise from north)."""
    a = math.radians(direction_deg)
    return speed * math.sin(a), speed * math.cos(a)


def zermelo_uniform(dx: float, dy: float, cu: float, cv: float, speed: float) -> tuple[float, float]:
    """Zermelo's problem in a uniform current, analytically: the time to cover the displacement ``(dx, dy)``
    at ``speed`` through water moving at ``(cu, cv)`` (same length and time units), and the heading through the
    water (rad, world frame). The optimal track is the straight line; the heading cancels the cross-current:
    ground speed ``s = c.d + sqrt(V^2 - (c x d)^2)`` along the unit direction ``d``. ``inf`` when unreachable."""
    dist = math.hypot(dx, dy)
    if dist == 0.0:
        return 0.0, 0.0
    ex, ey = dx / dist, dy / dist
    along, across = cu * ex + cv * ey, cu * ey - cv * ex
    if speed * speed < across * across:
        return math.inf, math.nan
    s = along + math.sqrt(speed * speed - across * across)
    if s <= 0.0:
        return math.inf, math.nan
    return dist / s, math.atan2(s * ey - cv, s * ex - cu)


class CurrentField:
    """A velocity field ``(x px, y px, t s) -> (u east, v north) m/s``, vectorised over arrays of points."""

    spec: str = ""
    stationary: bool = True
    """Whether the field is the same at every time (the planner and the observation use it)."""

    def velocity(self, x: FloatArray, y: FloatArray, t: float | FloatArray = 0.0) -> tuple[FloatArray, FloatArray]:
        raise NotImplementedError

    def max_speed(self) -> float:
        """An upper bound of the speed (m/s) anywhere at any time."""
        raise NotImplementedError

    def sample_grid(self, grid: OccupancyGrid, t: float = 0.0) -> tuple[FloatArray, FloatArray]:
        """(u, v), each (H, W), at the cell centres of ``grid`` at time ``t`` (figures, planners)."""
        iy, ix = np.mgrid[0 : grid.height, 0 : grid.width]
        u, v = self.velocity(ix + 0.5, iy + 0.5, t)
        return np.broadcast_to(u, iy.shape).copy(), np.broadcast_to(v, iy.shape).copy()


@dataclass(frozen=True)
class Uniform(CurrentField):
    """The same current everywhere: ``speed`` m/s towards ``direction_deg`` (degrees true)."""

    speed: float
    direction_deg: float
    spec: str = ""

    def velocity(self, x: FloatArray, y: FloatArray, t: float | FloatArray = 0.0) -> tuple[FloatArray, FloatArray]:
        u, v = compass_to_vector(self.speed, self.direction_deg)
        shape = np.broadcast(np.asarray(x), np.asarray(y)).shape
        return np.full(shape, u), np.full(shape, v)

    def max_speed(self) -> float:
        return abs(float(self.speed))


@dataclass(frozen=True)
class Sum(CurrentField):
    """The sum of fields (a current and the wind's leeway drift)."""

    parts: tuple[CurrentField, ...]
    spec: str = ""

    @property
    def stationary(self) -> bool:  # type: ignore[override]
        return all(p.stationary for p in self.parts)

    def velocity(self, x: FloatArray, y: FloatArray, t: float | FloatArray = 0.0) -> tuple[FloatArray, FloatArray]:
        us, vs = zip(*(p.velocity(x, y, t) for p in self.parts))
        return np.sum(np.broadcast_arrays(*us), axis=0), np.sum(np.broadcast_arrays(*vs), axis=0)

    def max_speed(self) -> float:
        return float(sum(p.max_speed() for p in self.parts))


@dataclass(frozen=True)
class RankineVortices(CurrentField):
    """Rankine vortices: around each centre ``(cx, cy)`` px the flow turns (anticlockwise for ``sense`` +1) at
    ``edge * r / R`` inside the core radius ``R`` px and ``edge * R / r`` outside it; the velocities add."""

    centres: tuple[tuple[float, float], ...]
    radii_px: tuple[float, ...]
    edge_mps: tuple[float, ...]
    senses: tuple[int, ...]
    spec: str = ""

    def velocity(self, x: FloatArray, y: FloatArray, t: float | FloatArray = 0.0) -> tuple[FloatArray, FloatArray]:
        x = np.asarray(x, np.float64)
        y = np.asarray(y, np.float64)
        u = np.zeros(np.broadcast(x, y).shape)
        v = np.zeros_like(u)
        for (cx, cy), radius, edge, sense in zip(self.centres, self.radii_px, self.edge_mps, self.senses):
            dx, dy = x - cx, y - cy
            r = np.hypot(dx, dy)
            # tangential speed over r: edge / R inside the core, edge R / r^2 outside (0 at the centre itself)
            k = np.where(r <= radius, edge / radius, edge * radius / np.maximum(r, 1e-12) ** 2)
            u -= sense * k * dy
            v += sense * k * dx
        return u, v

    def max_speed(self) -> float:
        return float(sum(abs(e) for e in self.edge_mps))


def random_vortices(grid: OccupancyGrid, n: int, seed: int, edge: float = 1.0, spec: str = "") -> RankineVortices:
    """``n`` Rankine vortices drawn from ``seed``: centres at random water cells, core radii 3-8% of the map's
    shorter side, edge speeds ``edge`` x U(0.5, 1) m/s, senses +-1."""
    rng = np.random.default_rng(seed)
    water = np.flatnonzero(~grid.occ)
    cells = rng.choice(water, size=n)
    iy, ix = np.divmod(cells, grid.width)
    cx, cy = ix + rng.random(n), iy + rng.random(n)
    side = min(grid.width, grid.height)
    radii = rng.uniform(0.03, 0.08, n) * side
    edges = edge * rng.uniform(0.5, 1.0, n)
    senses = rng.choice([-1, 1], size=n)
    return RankineVortices(
        tuple((float(a), float(b)) for a, b in zip(cx, cy)),
        tuple(float(r) for r in radii),
        tuple(float(e) for e in edges),
        tuple(int(s) for s in senses),
        spec,
    )


# ------------------------------------------------------------------------------------------------ gridded fields
class FaceField(CurrentField):
    """A field on the faces of the map's cells (a staggered "C" grid, as ocean models store velocities): ``ue``
    (H, W + 1) the east velocity on the west face of each cell (column W: the east edge), ``vn`` (H + 1, W) the
    north velocity on each south face. Inside a cell ``u`` is linear in x between the cell's west and east faces
    and ``v`` linear in y between its south and north faces, so where the faces' fluxes balance the interpolated
    field is exactly divergence-free in the whole cell, and the normal flow on a face with zero velocity is zero
    along all of it (the particle tracking of Ariane / TRACMASS uses the same interpolation).
    ``factor(t)`` scales the whole pattern in time (1 for a stationary field)."""

    def __init__(self, ue: FloatArray, vn: FloatArray, spec: str = "") -> None:
        self.ue, self.vn, self.spec = np.asarray(ue, np.float64), np.asarray(vn, np.float64), spec
        self.height, self.width = self.vn.shape[0] - 1, self.ue.shape[1] - 1

    def factor(self, t: float | FloatArray) -> float | FloatArray:
        return 1.0

    def pattern(self, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The pattern's velocity (before ``factor``) at points (world px; off the map: the nearest edge cell)."""
        x = np.clip(np.asarray(x, np.float64), 0.0, self.width - 1e-9)
        y = np.clip(np.asarray(y, np.float64), 0.0, self.height - 1e-9)
        ix, iy = np.floor(x).astype(np.intp), np.floor(y).astype(np.intp)
        fx, fy = x - ix, y - iy
        u = (1.0 - fx) * self.ue[iy, ix] + fx * self.ue[iy, ix + 1]
        v = (1.0 - fy) * self.vn[iy, ix] + fy * self.vn[iy + 1, ix]
        return u, v

    def velocity(self, x: FloatArray, y: FloatArray, t: float | FloatArray = 0.0) -> tuple[FloatArray, FloatArray]:
        u, v = self.pattern(x, y)
        f = self.factor(t)
        return u * f, v * f

    def divergence(self) -> FloatArray:
        """(H, W) net outflow of each cell (m/s x px / px): the faces' velocity differences."""
        return (self.ue[:, 1:] - self.ue[:, :-1]) + (self.vn[1:, :] - self.vn[:-1, :])

    def max_speed(self) -> float:
        """An upper bound over the cells and (``|factor| <= 1``) over time."""
        return float(np.hypot(np.abs(self.ue).max(), np.abs(self.vn).max()))


def _perimeter_runs(occ: NDArray[np.bool_]) -> list[list[tuple[str, int, int]]]:
    """The maximal runs of water along the map's edge, walking it anticlockwise from the south-west corner; each
    item is an open face ``(side, iy, ix)`` of an edge cell (side 'S', 'E', 'N' or 'W'). A run that wraps round
    the start is joined."""
    h, w = occ.shape
    faces = [("S", 0, ix) for ix in range(w)]
    faces += [("E", iy, w - 1) for iy in range(h)]
    faces += [("N", h - 1, ix) for ix in range(w - 1, -1, -1)]
    faces += [("W", iy, 0) for iy in range(h - 1, -1, -1)]
    runs: list[list[tuple[str, int, int]]] = []
    current: list[tuple[str, int, int]] = []
    for face in faces:
        if not occ[face[1], face[2]]:
            current.append(face)
        elif current:
            runs.append(current)
            current = []
    if current:
        if runs and not occ[faces[0][1], faces[0][2]]:
            runs[0] = current + runs[0]
        else:
            runs.append(current)
    return runs


class TidalStream(FaceField):
    """A tidal stream through a harbour computed from the map alone: the potential flow (irrotational,
    divergence-free, no flow through land) between the map's open boundaries, reversing with the M2 tide.

    The open boundaries are where the water meets the map's edge. The longest run of them is the sea, every other
    run the harbour's far side; the potential is 1 on the sea and 0 on the far side, Laplace's equation is solved
    on the water cells (five-point finite volumes, zero flux through land faces, the boundary value on each open
    face half a cell out) with scipy's sparse direct solver, and the velocity on each face is minus the
    potential's difference across it. The flood runs from the sea into the harbour.

    Scaling: the speed "in the narrowest passage" is the mean speed across the narrowest cross-section of the
    flow. The water is cut into ``bands`` bands of equal potential drop (cross-sections: equipotentials cross the
    flow); the mean cell-centre speed of each band is its section speed (``section_speeds``), and the field is
    scaled so that the largest equals ``peak`` m/s at the flood's peak: in a channel of constant width every
    cell then moves at ``peak``, in a channel that narrows the narrow part does (tested).
    Time: ``factor(t) = cos(2 pi (t / 3600 h + phase_h) / 12.42 h)``, ``phase_h`` the hours after peak flood
    at time 0.

    Needs the water to meet the map's edge in at least two places (sea and harbour); water cut off from every open
    boundary stays still.
    """

    def __init__(self, grid: OccupancyGrid, peak: float, phase_h: float = 0.0, bands: int = 40, spec: str = "") -> None:
        if not (math.isfinite(peak) and peak > 0):
            raise CurrentError(f"tidal peak speed must be a positive number of m/s, got {peak!r}")
        ue, vn, self.section_speeds = _potential_flow(grid, bands)
        scale = peak / float(self.section_speeds.max())
        super().__init__(ue * scale, vn * scale, spec)
        self.section_speeds = self.section_speeds * scale
        self.peak, self.phase_h = float(peak), float(phase_h)
        self.stationary = False

    def factor(self, t: float | FloatArray) -> float | FloatArray:
        return np.cos(2.0 * math.pi * (np.asarray(t, np.float64) + self.phase_h * 3600.0) / M2_PERIOD_S)


_FLOWS: dict[tuple[OccupancyGrid, int], tuple[FloatArray, FloatArray, FloatArray]] = {}


def _potential_flow(grid: OccupancyGrid, bands: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unscaled face velocities (ue, vn) of the potential flow of :class:`TidalStream` and the section-mean speed
    of each potential band (cached per grid)."""
    key = (grid, bands)
    if key in _FLOWS:
        return _FLOWS[key]
    occ = grid.occ
    runs = _perimeter_runs(occ)
    if len(runs) < 2:
        raise CurrentError(
            f"map {grid.name!r}: a tidal stream needs the water to meet the map's edge in two places (the sea and "
            f"the harbour's far side); it meets it in {len(runs)}"
        )
    phi, boundary, closed = _solve_potential(occ, runs)
    water = ~occ
    ue, vn = _face_velocities(phi, water, boundary)
    # the mean speed of the cells of each band of equal potential drop (a cross-section of the flow)
    uc, vc = 0.5 * (ue[:, :-1] + ue[:, 1:]), 0.5 * (vn[:-1, :] + vn[1:, :])
    moving = water & ~closed
    edges = np.linspace(0.0, 1.0, bands + 1)
    band = np.clip(np.digitize(phi[moving], edges) - 1, 0, bands - 1)
    area = np.bincount(band, minlength=bands).astype(np.float64)
    total = np.bincount(band, weights=np.hypot(uc, vc)[moving], minlength=bands)
    speeds = np.where(area > 0, total / np.maximum(area, 1.0), 0.0)
    _FLOWS[key] = (ue, vn, speeds)
    return ue, vn, speeds


Boundary = list[tuple[str, int, int, float]]
"""Open faces on the map's edge: (side, iy, ix, the potential half a cell out)."""


def _solve_potential(
    occ: NDArray[np.bool_], runs: list[list[tuple[str, int, int]]]
) -> tuple[FloatArray, Boundary, NDArray[np.bool_]]:
    """The potential on the water cells (1 on the longest open run of the edge, the sea; 0 on the others), the
    open boundary faces, and the water cut off from every open boundary (pinned at 0: it stays still)."""
    sea = max(range(len(runs)), key=lambda i: len(runs[i]))
    water = ~occ
    index = np.full(occ.shape, -1, np.int64)
    index[water] = np.arange(int(water.sum()))
    n = int(water.sum())
    rows: list[NDArray[np.int64]] = []
    cols: list[NDArray[np.int64]] = []
    vals: list[FloatArray] = []
    diag = np.zeros(n)
    rhs = np.zeros(n)
    # interior faces between two water cells: conductance 1
    for a, b in ((index[:, :-1], index[:, 1:]), (index[:-1, :], index[1:, :])):
        both = (a >= 0) & (b >= 0)
        i, j = a[both], b[both]
        rows += [i, j]
        cols += [j, i]
        vals += [-np.ones(i.size), -np.ones(i.size)]
        np.add.at(diag, i, 1.0)
        np.add.at(diag, j, 1.0)
    # open faces on the edge: the boundary value half a cell out (conductance 2)
    boundary: Boundary = []
    for r, run in enumerate(runs):
        value = 1.0 if r == sea else 0.0
        for side, iy, ix in run:
            k = index[iy, ix]
            diag[k] += 2.0
            rhs[k] += 2.0 * value
            boundary.append((side, iy, ix, value))
    labels, _ = ndimage.label(water)
    open_labels = {int(labels[iy, ix]) for _, iy, ix, _ in boundary}
    closed = water & ~np.isin(labels, list(open_labels))
    diag[index[closed]] += 1.0
    a_mat = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    a_mat = a_mat + sparse.diags(diag)
    phi = np.zeros(occ.shape)
    phi[water] = sparse_linalg.spsolve(a_mat.tocsc(), rhs)
    return phi, boundary, closed


def _face_velocities(phi: FloatArray, water: NDArray[np.bool_], boundary: Boundary) -> tuple[FloatArray, FloatArray]:
    """The flow through every cell face, east faces (H, W + 1) and north faces (H + 1, W): the potential drop
    between two water cells, and 2 (phi_cell - value) outwards through an open face of the edge."""
    h, w = phi.shape
    ue = np.zeros((h, w + 1))
    vn = np.zeros((h + 1, w))
    inner_x = water[:, :-1] & water[:, 1:]
    ue[:, 1:-1] = np.where(inner_x, phi[:, :-1] - phi[:, 1:], 0.0)
    inner_y = water[:-1, :] & water[1:, :]
    vn[1:-1, :] = np.where(inner_y, phi[:-1, :] - phi[1:, :], 0.0)
    for side, iy, ix, value in boundary:  # outward-pointing faces
        out = 2.0 * (phi[iy, ix] - value)
        if side == "S":
            vn[0, ix] = -out
        elif side == "N":
            vn[h, ix] = out
        elif side == "W":
            ue[iy, 0] = -out
        else:
            ue[iy, w] = out
    return ue, vn


class GriddedField(CurrentField):
    """A user's field resampled to the map's cell centres (``u``, ``v`` (H, W) m/s), bilinear between centres,
    the nearest centre's value beyond the outermost ones."""

    def __init__(self, u: FloatArray, v: FloatArray, spec: str = "") -> None:
        self.u, self.v, self.spec = np.asarray(u, np.float64), np.asarray(v, np.float64), spec
        self.height, self.width = self.u.shape

    def velocity(self, x: FloatArray, y: FloatArray, t: float | FloatArray = 0.0) -> tuple[FloatArray, FloatArray]:
        gx = np.clip(np.asarray(x, np.float64) - 0.5, 0.0, self.width - 1.0)
        gy = np.clip(np.asarray(y, np.float64) - 0.5, 0.0, self.height - 1.0)
        ix = np.minimum(np.floor(gx).astype(np.intp), self.width - 2) if self.width > 1 else np.zeros_like(gx, np.intp)
        iy = (
            np.minimum(np.floor(gy).astype(np.intp), self.height - 2) if self.height > 1 else np.zeros_like(gy, np.intp)
        )
        fx, fy = gx - ix, gy - iy
        ix1, iy1 = np.minimum(ix + 1, self.width - 1), np.minimum(iy + 1, self.height - 1)

        def bilinear(f: FloatArray) -> FloatArray:
            top = (1 - fx) * f[iy1, ix] + fx * f[iy1, ix1]
            bottom = (1 - fx) * f[iy, ix] + fx * f[iy, ix1]
            out: FloatArray = (1 - fy) * bottom + fy * top
            return out

        return bilinear(self.u), bilinear(self.v)

    def max_speed(self) -> float:
        return float(np.hypot(self.u, self.v).max())


def load_gridded(path: str | Path, grid: OccupancyGrid) -> GriddedField:
    """A user's current field on ``grid``.

    * CSV: a header and rows ``x,y,u,v`` (map px, world frame) or ``lat,lon,u,v`` (degrees; the map must be
      georeferenced), u east and v north in m/s, on a regular grid (every combination of the distinct x / lat
      and y / lon values present once).
    * NetCDF (``.nc``, through xarray): variables ``u`` and ``v`` (m/s; ``units`` checked when present) on
      dimensions ``(y, x)`` in map px or ``(lat, lon)`` in degrees.

    The field is interpolated linearly to the map's cell centres; centres outside the file's grid take the nearest
    edge value. Anything else (missing columns or variables, an irregular grid, NaNs in the water, units other
    than m/s, lat/lon on a map without a georeference) is a :class:`CurrentError` naming it.
    """
    p = Path(path)
    where = f"current file {str(p)!r}"
    if not p.is_file():
        raise CurrentError(f"{where}: no such file")
    if p.suffix.lower() == ".csv":
        axes, u, v = _read_csv(p, where)
    elif p.suffix.lower() in (".nc", ".nc4", ".netcdf"):
        axes, u, v = _read_netcdf(p, where)
    else:
        raise CurrentError(f"{where}: expected a .csv or .nc file")
    (name_a, a), (name_b, b) = axes
    if not (np.isfinite(u).all() and np.isfinite(v).all()):
        raise CurrentError(f"{where}: u and v must be finite numbers (m/s); the file holds NaN or infinity")
    fastest = float(np.hypot(u, v).max())
    if fastest > MAX_CURRENT_MPS:
        raise CurrentError(f"{where}: a current of {fastest:.3g} m/s is beyond any sea's ({MAX_CURRENT_MPS:g} m/s at "
                           "most; is the unit m/s?)")  # fmt: skip
    iy, ix = np.mgrid[0 : grid.height, 0 : grid.width]
    if name_a == "y":
        qa, qb = iy + 0.5, ix + 0.5
    else:
        if grid.georef is None or "transform" not in grid.georef:
            raise CurrentError(f"{where}: a lat/lon field needs a georeferenced map; {grid.name!r} has none")
        from usvnav.maps.harbour import Georef

        lon, lat = Georef(grid.georef, grid.height).px_to_lonlat((ix + 0.5).ravel(), (iy + 0.5).ravel())
        qa, qb = lat.reshape(iy.shape), lon.reshape(iy.shape)
    inside = (qa >= a.min()) & (qa <= a.max()) & (qb >= b.min()) & (qb <= b.max())
    if not inside.any():
        raise CurrentError(
            f"{where}: the field ({name_a} {a.min():g} to {a.max():g}, {name_b} {b.min():g} to {b.max():g}) does not "
            f"overlap map {grid.name!r} ({name_a} {qa.min():.6g} to {qa.max():.6g}, {name_b} {qb.min():.6g} to "
            f"{qb.max():.6g})"
        )
    from scipy.interpolate import RegularGridInterpolator

    out = []
    for f in (u, v):
        interp = RegularGridInterpolator((a, b), f, method="linear", bounds_error=False, fill_value=None)
        pts = np.stack([np.clip(qa, a.min(), a.max()), np.clip(qb, b.min(), b.max())], axis=-1)
        out.append(interp(pts))
    return GriddedField(out[0], out[1], f"file:{p}")


def _regular(values: FloatArray, name: str, where: str) -> FloatArray:
    axis = np.unique(values)
    if axis.size < 2:
        raise CurrentError(f"{where}: the grid needs at least two distinct {name} values")
    return axis


def _read_csv(p: Path, where: str) -> tuple[list[tuple[str, FloatArray]], FloatArray, FloatArray]:
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # numpy warns of an empty file and returns nothing: refused here
            data = np.genfromtxt(p, delimiter=",", names=True, dtype=np.float64, encoding="utf-8")
    except (ValueError, OSError, IndexError, UnicodeDecodeError, UserWarning) as exc:
        first = "; ".join(line.strip() for line in str(exc).strip().splitlines()[:2]) or "the file is empty"
        raise CurrentError(f"{where}: not a readable CSV ({first})") from None
    names = tuple(n.lower() for n in (data.dtype.names or ()))
    if {"u", "v"} - set(names) or not ({"x", "y"} <= set(names) or {"lat", "lon"} <= set(names)):
        raise CurrentError(f"{where}: expected columns x,y,u,v (map px) or lat,lon,u,v (degrees), got {names}")
    data = np.atleast_1d(data)
    cols = {n.lower(): np.asarray(data[n], np.float64) for n in data.dtype.names or ()}  # type: ignore[call-overload]
    first, second = ("y", "x") if "x" in cols else ("lat", "lon")
    if not (np.isfinite(cols[first]).all() and np.isfinite(cols[second]).all()):
        raise CurrentError(f"{where}: the {first}/{second} columns must be finite numbers")
    a = _regular(cols[first], first, where)
    b = _regular(cols[second], second, where)
    if cols[first].size != a.size * b.size:
        raise CurrentError(
            f"{where}: not a regular grid: {cols[first].size} rows for {a.size} x {b.size} distinct {first}/{second}"
        )
    ia, ib = np.searchsorted(a, cols[first]), np.searchsorted(b, cols[second])
    seen = np.zeros((a.size, b.size), bool)
    seen[ia, ib] = True
    if not seen.all():
        raise CurrentError(f"{where}: not a regular grid: some {first}/{second} pairs are missing or repeated")
    u = np.empty((a.size, b.size))
    v = np.empty((a.size, b.size))
    u[ia, ib], v[ia, ib] = cols["u"], cols["v"]
    return [(first, a), (second, b)], u, v


def _read_netcdf(p: Path, where: str) -> tuple[list[tuple[str, FloatArray]], FloatArray, FloatArray]:
    try:
        import xarray as xr
    except ImportError:
        raise CurrentError(f"{where}: reading NetCDF needs xarray: pip install 'usvnav[sea]'") from None
    try:
        ds = xr.open_dataset(p)
    except Exception as exc:  # xarray raises many kinds for a file it cannot read
        first = str(exc).strip().split(". ")[0].splitlines()[0].rstrip(":") if str(exc).strip() else ""
        raise CurrentError(f"{where}: not a readable NetCDF file ({type(exc).__name__}: {first})") from None
    with ds:
        if "u" not in ds or "v" not in ds:
            raise CurrentError(f"{where}: expected variables 'u' and 'v', got {sorted(map(str, ds.data_vars))}")
        for name in ("u", "v"):
            units = str(ds[name].attrs.get("units", "m/s")).replace(" ", "")
            if units not in ("m/s", "ms-1", "ms^-1", "m.s-1", "meter/second", "metre/second", "m s-1"):
                raise CurrentError(f"{where}: {name} must be in m/s, its units say {ds[name].attrs['units']!r}")
        dims = tuple(str(d) for d in ds["u"].dims)
        if dims not in (("y", "x"), ("lat", "lon")) or tuple(str(d) for d in ds["v"].dims) != dims:
            raise CurrentError(f"{where}: u and v must have dimensions (y, x) in map px or (lat, lon), got {dims}")
        a = np.asarray(ds[dims[0]].values, np.float64)
        b = np.asarray(ds[dims[1]].values, np.float64)
        u = np.asarray(ds["u"].values, np.float64)
        v = np.asarray(ds["v"].values, np.float64)
    for axis, name in ((a, dims[0]), (b, dims[1])):
        if axis.size < 2 or not np.isfinite(axis).all() or not (np.diff(axis) > 0).all():
            raise CurrentError(f"{where}: coordinate {name!r} must be at least two increasing finite values")
    return [(dims[0], a), (dims[1], b)], u, v


# ------------------------------------------------------------------------------------------------------ specs
MAX_CURRENT_MPS = 15.0
"""The fastest current accepted (m/s): the strongest tidal races (Saltstraumen, the Moskstraumen) run at
about 10 m/s; anything faster is a unit mistake, and far faster overflows the arithmetic."""
MAX_WIND_MPS = 80.0
"""The strongest wind accepted (m/s): above the strongest gusts a tropical cyclone has been measured to bring."""


def _speed(value: float, spec: str, what: str, limit: float = MAX_CURRENT_MPS) -> float:
    if not 0 <= value <= limit:
        raise CurrentError(f"{spec!r}: {what} must be 0 to {limit:g} m/s, got {value:g}")
    return value


def _numbers(text: str, spec: str, n_min: int, n_max: int) -> list[float]:
    parts = [s for s in text.split(",") if s.strip()]
    try:
        values = [float(s) for s in parts]
    except ValueError:
        raise CurrentError(f"current {spec!r}: expected numbers after the ':', got {text!r}") from None
    if not n_min <= len(values) <= n_max or not all(math.isfinite(v) for v in values):
        raise CurrentError(f"current {spec!r}: expected {n_min}-{n_max} finite numbers after the ':'")
    return values


CURRENT_KINDS = ("uniform:SPEED,DIR", "vortices:N,SEED[,EDGE]", "tidal:PEAK,flood|ebb|HOURS", "file:PATH")


def parse_current(spec: str | None, grid: OccupancyGrid, wind: str | None = None) -> CurrentField | None:
    """The field of a spec (module docstring) on ``grid``, plus the leeway drift of ``wind`` (``SPEED,DIR``:
    m/s, degrees true it blows from); None when neither is given."""
    fields: list[CurrentField] = []
    if spec:
        fields.append(_parse_one(spec.strip(), grid))
    if wind:
        speed, frm = _numbers(wind, f"wind {wind}", 2, 2)
        _speed(speed, f"wind {wind}", "the wind speed", MAX_WIND_MPS)
        fields.append(Uniform(LEEWAY * speed, (frm + 180.0) % 360.0, f"leeway of wind {wind}"))
    if not fields:
        return None
    if len(fields) == 1:
        return fields[0]
    return Sum(tuple(fields), " + ".join(f.spec for f in fields))


def _parse_one(spec: str, grid: OccupancyGrid) -> CurrentField:
    kind, sep, rest = spec.partition(":")
    kind = kind.strip().lower()
    if not sep:
        raise CurrentError(f"current {spec!r}: expected KIND:ARGS, one of {', '.join(CURRENT_KINDS)}")
    if kind == "uniform":
        speed, direction = _numbers(rest, spec, 2, 2)
        _speed(speed, f"current {spec}", "the speed")
        return Uniform(speed, direction % 360.0, spec)
    if kind == "vortices":
        values = _numbers(rest, spec, 2, 3)
        n, seed = values[0], values[1]
        if n != int(n) or not 1 <= n <= 100 or seed != int(seed) or seed < 0:
            raise CurrentError(f"current {spec!r}: N must be an integer 1-100 and SEED an integer >= 0")
        edge = values[2] if len(values) > 2 else 1.0
        if edge <= 0:
            raise CurrentError(f"current {spec!r}: the edge speed must be > 0 m/s")
        _speed(edge, f"current {spec}", "the edge speed")
        return random_vortices(grid, int(n), int(seed), edge, spec)
    if kind == "tidal":
        peak_text, _, phase_text = rest.partition(",")
        peak = _speed(_numbers(peak_text, spec, 1, 1)[0], f"current {spec}", "the peak speed")
        phase_text = phase_text.strip().lower() or "flood"
        if phase_text in ("flood", "ebb"):
            phase_h = 0.0 if phase_text == "flood" else M2_PERIOD_S / 7200.0
        else:
            phase_h = _numbers(phase_text, spec, 1, 1)[0]
        return TidalStream(grid, peak, phase_h, spec=spec)
    if kind == "file":
        if not rest.strip():
            raise CurrentError(f"current {spec!r}: expected file:PATH")
        return load_gridded(rest.strip(), grid)
    raise CurrentError(f"current {spec!r}: unknown kind {kind!r}; one of {', '.join(CURRENT_KINDS)}")
