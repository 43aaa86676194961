"""The :class:`Route` every planner's result becomes: one typed object over the plan JSON of ``usvnav plan``
(success and outcome, the path in px, metres and latitude/longitude, times where known, clearance, metrics)
with its exports (GeoJSON, QGroundControl WPL, CSV, JSON) and its figure."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.io import atomic_write_bytes, atomic_write_json
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario


@dataclass(frozen=True, eq=False)
class Route:
    """A planned route on a map. ``result`` is the plan JSON (the shape ``usvnav plan --json`` writes and
    ``usvnav eval`` reads); everything else is read from it. Lengths and clearances in metres are None on a map
    without a ground scale (:attr:`usvnav.maps.OccupancyGrid.has_scale`)."""

    result: dict[str, Any]
    grid: OccupancyGrid
    mission: Scenario

    @property
    def method(self) -> str:
        """The planner: ``rl``, ``fmm``, ``astar``, ``apf`` or ``time-optimal``."""
        return str(self.result.get("method", self.result["metrics"].get("method", "")))

    @property
    def success(self) -> bool:
        """Whether the route reaches the goal area without touching land."""
        return bool(self.result["success"])

    @property
    def outcome(self) -> str:
        """``success``, ``collision``, or why there is no route (``no arrival`` of a policy, ``no path`` of a
        search, or the time-optimal planner's reason)."""
        if self.success:
            return "success"
        if self.result["collision"]:
            return "collision"
        if self.method == "rl":
            return "no arrival"
        return str(self.result["metrics"].get("reason") or "no path")

    @property
    def path_px(self) -> NDArray[np.float64]:
        """(K, 3) poses ``(x, y, phi)``: px, and the heading in rad counter-clockwise from the map's +x."""
        return np.asarray(self.result["vessels"][0]["path"], np.float64)

    @property
    def lat_lon(self) -> NDArray[np.float64] | None:
        """(K, 2) WGS84 latitude and longitude of every pose (None: the map is not georeferenced)."""
        v = self.result["vessels"][0]
        return np.asarray(v["lat_lon"], np.float64) if "lat_lon" in v else None

    @property
    def path_m(self) -> NDArray[np.float64] | None:
        """(K, 2) positions in metres from the map's south-west corner (None: the map has no scale)."""
        return self.path_px[:, :2] * self.grid.metres_per_px if self.grid.has_scale else None

    @property
    def times_s(self) -> NDArray[np.float64] | None:
        """The time each pose is reached, s from departure, where the planner knows it (time-optimal), else None."""
        v = self.result["vessels"][0]
        if "time_s" not in v:
            return None
        t = np.asarray(v["time_s"], np.float64)
        return t - t[0]

    @property
    def steps(self) -> int:
        """Moves of the route (policy steps, or legs of a planned path)."""
        return int(self.result["steps"])

    @property
    def metrics(self) -> dict[str, Any]:
        """Every metric of the plan JSON (length, clearance, turns, the geodesic, planning time, ...)."""
        return dict(self.result["metrics"])

    @property
    def length_px(self) -> float:
        return float(self.result["metrics"]["path_length_px"])

    @property
    def length_m(self) -> float | None:
        return self.length_px * self.grid.metres_per_px if self.grid.has_scale else None

    @property
    def min_clearance_px(self) -> float:
        """The least distance from the path to land, px (sampled every 0.5 px along it)."""
        return float(self.result["metrics"]["min_clearance_px"])

    @property
    def min_clearance_m(self) -> float | None:
        return self.min_clearance_px * self.grid.metres_per_px if self.grid.has_scale else None

    def to_json(self, path: str | Path | None = None) -> dict[str, Any]:
        """The plan JSON; written atomically to ``path`` if given."""
        if path is not None:
            atomic_write_json(Path(path), self.result, indent=1)
        return self.result

    def to_geojson(self, path: str | Path | None = None) -> dict[str, Any]:
        """A GeoJSON FeatureCollection of the route (lon, lat); written to ``path`` if given. Needs a georeference."""
        from usvnav.evaluation.export import geojson

        doc = geojson(self.result)
        if path is not None:
            atomic_write_json(Path(path), doc, indent=1)
        return doc

    def to_qgc_wpl(self, path: str | Path | None = None, speed_mps: float | None = None) -> str:
        """The route as a QGroundControl / ArduPilot mission (``QGC WPL 110``: home, a speed command if
        ``speed_mps`` is given, one waypoint per pose); written to ``path`` if given. Needs a georeference."""
        from usvnav.evaluation.export import qgc_wpl

        if not self.success:
            raise MapError(f"the {self.method} route does not arrive ({self.outcome}): no mission to hand to a vehicle")
        _check_speed(speed_mps)
        if self.lat_lon is None:
            raise MapError(f"map {self.grid.name!r} is not georeferenced: a mission needs latitude and longitude")
        text = qgc_wpl(self.lat_lon.tolist(), [float(p[2]) for p in self.path_px], speed_mps)
        if path is not None:
            atomic_write_bytes(Path(path), text.encode())
        return text

    def to_csv(self, path: str | Path | None = None, speed_mps: float | None = None) -> str:
        """The route as CSV (px; metres and lat/lon where known; the heading command of every step; times at
        ``speed_mps``); written to ``path`` if given."""
        from usvnav.evaluation.export import path_csv

        _check_speed(speed_mps)
        if speed_mps is not None and not self.grid.has_scale:
            raise MapError(f"a speed in m/s needs a map with a scale in metres; {self.grid.name!r} has none")
        text = path_csv(self.result, self.grid.metres_per_px, speed_mps)
        if path is not None:
            atomic_write_bytes(Path(path), text.encode())
        return text

    def plot(self, path: str | Path, title: str | None = None) -> Path:
        """The route on the map as a figure file (PNG, PDF, SVG by the suffix)."""
        from usvnav.evaluation.plots import plot_trajectories

        plot_trajectories(self.grid, self.result, path, title=title or f"{self.result['map']}: {self.method}")
        return Path(path)

    def summary(self) -> str:
        """One line a user reads: outcome, length against the geodesic, clearance, and the planner's costs."""
        m = self.result["metrics"]
        if self.method == "rl":
            return self._rl_summary(m)
        if self.method == "time-optimal":
            return self._time_optimal_summary(m)
        if not self.success:
            return f"{self.method}: {self.outcome} (planned in {m['planning_s'] * 1000:.0f} ms)"
        return (
            f"{self.method}: {self.outcome}, path {m['path_length_px']:.1f} px{self._metres(self.length_m)} "
            f"({m['ratio_to_geodesic']:.3f} x geodesic {m['geodesic_px']:.1f} px), min clearance "
            f"{m['min_clearance_px']:.1f} px{self._metres(self.min_clearance_m)}, {m['infeasible_turns']} turns over "
            f"{m['max_turn_deg_allowed']:g} deg at {self.result['speed']:g} px/step, planned in "
            f"{m['planning_s'] * 1000:.0f} ms"
        )

    @staticmethod
    def _metres(value: float | None) -> str:
        return "" if value is None else f" ({value:.0f} m)"

    def _rl_summary(self, m: dict[str, Any]) -> str:
        lookahead = self.result.get("lookahead")
        return (
            f"rl on {self.result['map']}: {self.outcome} in {self.steps} steps, path {m['path_length_px']:.1f} px"
            f"{self._metres(self.length_m)} ({m['ratio_to_geodesic']:.2f} x geodesic), min clearance "
            f"{m['min_clearance_px']:.1f} px{self._metres(self.min_clearance_m)}, "
            f"{m['decision_s_per_step'] * 1e6:.0f} us per decision"
            + (f" (looking {lookahead} steps ahead)" if lookahead else "")
        )

    def _time_optimal_summary(self, m: dict[str, Any]) -> str:
        from usvnav.sea.vessel import VESSELS

        if not self.success:
            return f"time-optimal: {self.outcome}"
        sea = self.result["sea"]
        vessel = VESSELS[sea["vessel"]]
        times = self.times_s
        assert times is not None
        scale = "" if self.grid.has_scale else "; the map has no scale: 1 m/px"
        return (
            f"time-optimal: arrives after {times[-1] / 60:.1f} min ({vessel.name}, "
            f"{vessel.speed_mps:g} m/s through the water, {sea['current'] or 'calm water'}{scale}), path "
            f"{m['path_length_px']:.1f} px{self._metres(self.length_m)} in {self.steps} legs, planned in "
            f"{m['planning_s'] * 1000:.0f} ms"
        )


def _check_speed(speed_mps: float | None) -> None:
    if speed_mps is not None and not (np.isfinite(speed_mps) and speed_mps > 0):
        raise MapError(f"a vessel speed must be a positive number of m/s, got {speed_mps}")
