"""The occupancy-grid type.

Frame (docs/guide/maps.md): world coordinates ``(x, y)`` in pixels, origin at the map's south-west corner,
x east, y north.
The grid is ``occ[iy, ix]`` with ``iy = floor(y)``, ``ix = floor(x)``; row 0 is the *southern* edge and
``True`` means obstacle (land, shallow water). Image files store row 0 = north; the flip happens in
:mod:`usvnav.maps.io` only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray


class MapError(ValueError):
    """A map, or a start/goal on it, that cannot be used. The message is one line naming the problem."""


class LatLon(NamedTuple):
    """A position in WGS84 latitude and longitude (degrees), with an optional bearing (degrees clockwise from
    north) for a start: how a mission is given on a georeferenced map (plain tuples are px)."""

    lat: float
    lon: float
    bearing_deg: float | None = None


@dataclass(frozen=True)
class Scenario:
    """Where a mission starts and where it ends on a map.

    ``start`` is ``(x, y, phi)`` in px and rad; ``goal`` is the goal point ``(x, y)`` in px and the goal area is
    the axis-aligned square of half-size ``goal_half`` px centred on it (the paper's yellow square).
    """

    start: tuple[float, float, float]
    goal: tuple[float, float]
    goal_half: float = 20.0

    def in_goal(self, x: float, y: float) -> bool:
        """Whether the point ``(x, y)`` px lies in the goal area (the closed square)."""
        return abs(x - self.goal[0]) <= self.goal_half and abs(y - self.goal[1]) <= self.goal_half


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A binary raster map with an optional georeference.

    Attributes:
        occ: ``bool`` array ``occ[iy, ix]``, True = obstacle, row 0 = south.
        name: a short identifier (preset name or file stem).
        scenario: the default start and goal on this map, if it has one.
        metres_per_px: ground size of one pixel; 1.0 for synthetic maps.
        georef: the sidecar metadata of a georeferenced map (``crs``, ``transform``, ``bbox``, ``source``), or
            None.
    """

    occ: NDArray[np.bool_]
    name: str = "map"
    scenario: Scenario | None = None
    metres_per_px: float = 1.0
    georef: dict[str, Any] | None = field(default=None)

    def __post_init__(self) -> None:
        occ = np.asarray(self.occ)
        if occ.ndim != 2:
            raise MapError(f"map {self.name!r}: occupancy grid must be 2-D, got shape {occ.shape}")
        if occ.shape[0] < 2 or occ.shape[1] < 2:
            raise MapError(f"map {self.name!r}: occupancy grid {occ.shape} is too small (need at least 2 x 2)")
        if occ.dtype != np.bool_:
            raise MapError(f"map {self.name!r}: occupancy grid must be bool, got {occ.dtype}")
        if occ.all():
            raise MapError(f"map {self.name!r}: every cell is an obstacle (all land)")
        if not (np.isfinite(self.metres_per_px) and self.metres_per_px > 0):
            raise MapError(f"map {self.name!r}: metres_per_px must be a positive number, got {self.metres_per_px}")
        occ = np.ascontiguousarray(occ)
        occ.setflags(write=False)
        object.__setattr__(self, "occ", occ)

    @property
    def has_scale(self) -> bool:
        """Whether the map has a ground scale (a georeference or a ``metres_per_px`` other than 1): lengths in
        metres mean something only then."""
        return self.georef is not None or self.metres_per_px != 1.0

    @property
    def height(self) -> int:
        """Number of rows (extent in y, px)."""
        return int(self.occ.shape[0])

    @property
    def width(self) -> int:
        """Number of columns (extent in x, px)."""
        return int(self.occ.shape[1])

    def is_obstacle(self, x: float, y: float) -> bool:
        """True when the point is in an obstacle cell or off the map."""
        if not (np.isfinite(x) and np.isfinite(y)):
            return True
        if not (0.0 <= x < self.width and 0.0 <= y < self.height):
            return True
        return bool(self.occ[int(np.floor(y)), int(np.floor(x))])

    def with_scenario(self, scenario: Scenario) -> OccupancyGrid:
        """A copy of this grid with another default scenario."""
        return OccupancyGrid(self.occ, self.name, scenario, self.metres_per_px, self.georef)

    def with_mission(
        self,
        start: tuple[float, float, float] | None,
        goal: tuple[float, float] | None,
        goal_half: float | None = None,
    ) -> OccupancyGrid | None:
        """This grid with its mission changed where given (``start`` x, y, phi in px and rad; ``goal`` x, y;
        ``goal_half`` px), the rest kept from its own scenario; None when it has none and start or goal is
        missing."""
        base = self.scenario
        if base is None and (start is None or goal is None):
            return None
        s = start if start is not None else base.start  # type: ignore[union-attr]
        g = goal if goal is not None else base.goal  # type: ignore[union-attr]
        h = goal_half if goal_half is not None else (base.goal_half if base is not None else 20.0)
        mission = Scenario((float(s[0]), float(s[1]), float(s[2])), (float(g[0]), float(g[1])), float(h))
        return self.with_scenario(mission)
