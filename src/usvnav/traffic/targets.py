"""Targets: other vessels whose position is known at every time, from a constant velocity or a track.

A target is given by rows ``(t_s, x, y, cog_deg, sog)`` (SPEC section 9's traffic file): one row is a constant
velocity from ``t_s`` on (its course and speed); several rows are a track, linearly interpolated between them and
continued at the last row's course and speed after it. Before its first row a target is not on the water (its
position is NaN there). ``sog`` is in the unit of the positions per second (px/s, m/s).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def course_to_heading(cog_deg: float | FloatArray) -> float | FloatArray:
    """A true course (degrees clockwise from north) as a heading (radians counter-clockwise from +x, east)."""
    return np.pi / 2 - np.radians(cog_deg)


def heading_to_course(phi: float | FloatArray) -> float | FloatArray:
    """A heading (radians counter-clockwise from east) as a true course in [0, 360) degrees."""
    return np.mod(90.0 - np.degrees(phi), 360.0)


def course_of(v: FloatArray) -> FloatArray:
    """The true course (degrees clockwise from north, in [0, 360)) of velocities or displacements ``v`` (..., 2)."""
    v = np.asarray(v, np.float64)
    return np.mod(np.degrees(np.arctan2(v[..., 0], v[..., 1])), 360.0)


def velocity(cog_deg: float | FloatArray, sog: float | FloatArray) -> FloatArray:
    """(..., 2) the east and north components of a course over ground and a speed over ground."""
    c = np.radians(np.asarray(cog_deg, np.float64))
    s = np.asarray(sog, np.float64)
    return np.stack([s * np.sin(c), s * np.cos(c)], axis=-1)


@dataclass(frozen=True)
class Targets:
    """Every target's rows, in time order: ``ids`` (K,) and per target ``(t_s, x, y, vx, vy)`` arrays, the velocity
    of row j being the one it holds from row j's time on (towards row j + 1, or its own course and speed on the
    last row)."""

    ids: tuple[str, ...]
    rows: tuple[FloatArray, ...]
    """Per target an (R, 5) array ``t_s, x, y, vx, vy``."""

    @classmethod
    def from_rows(cls, rows: Sequence[tuple[str, float, float, float, float, float]]) -> Targets:
        """Targets from rows ``(id, t_s, x, y, cog_deg, sog)``, grouped by id in their first appearance's order;
        a bad row is a ``ValueError`` of one line naming the target."""
        order: dict[str, list[tuple[float, ...]]] = {}
        for row in rows:
            ident, *values = row
            numbers = tuple(float(v) for v in values)
            if len(numbers) != 5 or not all(math.isfinite(v) for v in numbers):
                raise ValueError(f"target {ident}: a row needs finite t_s, x, y, cog_deg, sog; got {values}")
            if numbers[4] < 0:
                raise ValueError(f"target {ident}: speed over ground {numbers[4]:g} is negative")
            order.setdefault(str(ident), []).append(numbers)
        return cls(tuple(order), tuple(_track(ident, r) for ident, r in order.items()))

    def scaled(self, factor: float) -> Targets:
        """The same targets with lengths multiplied by ``factor`` (px to metres: the map's metres per px)."""
        rows = tuple(np.concatenate([r[:, :1], r[:, 1:] * factor], axis=1) for r in self.rows)
        return Targets(self.ids, rows)

    def positions(self, t_s: float | FloatArray) -> FloatArray:
        """(K, T, 2) every target's position at the times ``t_s`` (T,); NaN before a target's first row."""
        t = np.atleast_1d(np.asarray(t_s, np.float64))
        out = np.full((len(self.rows), t.size, 2), np.nan)
        for k, r in enumerate(self.rows):
            j = np.searchsorted(r[:, 0], t, side="right") - 1  # the row in force at each time
            on = j >= 0
            jj = j[on]
            dt = t[on] - r[jj, 0]
            out[k, on, 0] = r[jj, 1] + r[jj, 3] * dt
            out[k, on, 1] = r[jj, 2] + r[jj, 4] * dt
        return out

    def velocities(self, t_s: float | FloatArray) -> FloatArray:
        """(K, T, 2) every target's velocity (east, north) at the times ``t_s``; NaN before its first row."""
        t = np.atleast_1d(np.asarray(t_s, np.float64))
        out = np.full((len(self.rows), t.size, 2), np.nan)
        for k, r in enumerate(self.rows):
            j = np.searchsorted(r[:, 0], t, side="right") - 1
            on = j >= 0
            out[k, on] = r[j[on], 3:5]
        return out


PX_COLUMNS = ("id", "t_s", "x", "y", "cog_deg", "sog_mps")
"""The header of a traffic file on a map with a scale (SPEC section 9): x, y in px, speed in m/s."""
GEO_COLUMNS = ("id", "t_s", "lat", "lon", "cog_deg", "sog_kn")
"""The header of a traffic file on a georeferenced map (WGS84, knots)."""


def traffic_csv_rows(text: str, source: str = "traffic file") -> tuple[tuple[str, ...], list[tuple[Any, ...]]]:
    """The header (:data:`PX_COLUMNS` or :data:`GEO_COLUMNS`) and the rows ``(id, five numbers)`` of a traffic
    CSV as given; a file that cannot be read is a ``ValueError`` of one line naming the file and the line."""
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise ValueError(f"{source} is empty: it needs the header {','.join(PX_COLUMNS)} and a row per target state")
    header = tuple(c.strip() for c in rows[0])
    if header not in (PX_COLUMNS, GEO_COLUMNS):
        raise ValueError(f"{source}: the header must be {','.join(PX_COLUMNS)} or {','.join(GEO_COLUMNS)}, got "
                         f"{','.join(header)}")  # fmt: skip
    parsed: list[tuple[Any, ...]] = []
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise ValueError(f"{source} line {line}: {len(row)} values, the header has {len(header)}")
        try:
            numbers = tuple(float(c) for c in row[1:])
        except ValueError:
            raise ValueError(f"{source} line {line}: {', '.join(header[1:])} must be numbers") from None
        if not all(math.isfinite(v) for v in numbers):
            raise ValueError(f"{source} line {line}: {', '.join(header[1:])} must be finite numbers")
        parsed.append((row[0].strip(), *numbers))
    if not parsed:
        raise ValueError(f"{source} has a header but no target row")
    return header, parsed


def read_traffic_csv(text: str, metres_per_px: float | None, source: str = "traffic file") -> Targets:
    """Targets from a traffic CSV in the px frame (:data:`PX_COLUMNS`), speeds converted to px/s with the map's
    scale; a file that cannot be read is a ``ValueError`` of one line naming the file and the line."""
    header, rows = traffic_csv_rows(text, source)
    if header == GEO_COLUMNS:
        raise ValueError(f"{source} gives lat/lon: read it against a georeferenced map (not a px frame)")
    if not (metres_per_px is not None and metres_per_px > 0):
        raise ValueError(f"{source} gives speeds in m/s: the map needs a scale (metres per px) to use them")
    try:
        return Targets.from_rows([(i, t, x, y, cog, sog / metres_per_px) for i, t, x, y, cog, sog in rows])
    except ValueError as error:
        raise ValueError(f"{source}: {error}") from None


def _track(ident: str, rows: list[tuple[float, ...]]) -> FloatArray:
    """(R, 5) ``t_s, x, y, vx, vy``: between rows the velocity that joins them, after the last its own."""
    r = np.array(rows, np.float64)
    if np.any(np.diff(r[:, 0]) <= 0):
        raise ValueError(f"target {ident}: its rows' times must increase (got t_s {r[:, 0].tolist()})")
    out = np.empty((len(r), 5))
    out[:, :3] = r[:, :3]
    out[-1, 3:] = velocity(r[-1, 3], r[-1, 4])
    dt = np.diff(r[:, 0])[:, None]
    out[:-1, 3:] = np.diff(r[:, 1:3], axis=0) / dt
    return out
