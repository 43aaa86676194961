"""The :class:`Route` every planner's result becomes: one typed object over the plan JSON of ``usvnav plan``
(success and outcome, the path in px, metres and latitude/longitude, times where known, clearance, metrics)
with its exports (GeoJSON, QGroundControl WPL, CSV, JSON) and its figure."""

from __future__ import annotations

import json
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
        reason = self.result["metrics"].get("reason")
        if reason:
            return str(reason)
        return "no arrival" if self.method == "rl" else "no path"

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
        """The time each pose is reached, s from departure: the time-optimal planner's own, every other planner's
        at the speed it was timed at (:meth:`timed`; maps with a scale), else None."""
        v = self.result["vessels"][0]
        if "time_s" not in v:
            return None
        t = np.asarray(v["time_s"], np.float64)
        return t - t[0]

    @property
    def true_bearings_deg(self) -> NDArray[np.float64] | None:
        """(K,) the true bearing (deg clockwise from true north) of the course sailed into each pose (the start:
        its own heading), None on a map that is not georeferenced."""
        if self.lat_lon is None or self.grid.georef is None:
            return None
        from usvnav.maps.harbour import Georef

        p = self.path_px
        return Georef(self.grid.georef, self.grid.height).true_bearing(p[:, 0], p[:, 1], p[:, 2])

    @property
    def margin(self) -> dict[str, Any] | None:
        """The safety margin and what the route gave it (``clearance_px`` asked, ``clearance_kept_px`` between
        leaving and entering it, ``leaves_margin_px`` / ``enters_margin_px`` the legs inside it at either end;
        ``_m`` as well on a map with a scale), None for a route planned without one."""
        m = self.result["metrics"].get("margin")
        return dict(m) if m is not None else None

    def timed(self, speed_mps: float) -> Route:
        """This route with the time each pose is reached at ``speed_mps`` over the ground (s from departure) and
        that speed (a map with a scale)."""
        _check_speed(speed_mps)
        if not self.grid.has_scale:
            raise MapError(f"a speed in m/s needs a map with a scale in metres; {self.grid.name!r} has none")
        result = json.loads(json.dumps(self.result))
        for v in result["vessels"]:
            p = np.asarray(v["path"], np.float64)
            d = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p[:, :2], axis=0).T))]) * self.grid.metres_per_px
            v["time_s"] = [float(t) for t in d / speed_mps]
        result["speed_mps"] = float(speed_mps)
        result["metrics"]["duration_s"] = result["vessels"][0]["time_s"][-1]
        return Route(result, self.grid, self.mission)

    @property
    def encounters(self) -> list[dict[str, Any]] | None:
        """Per target of a plan with traffic the judge's verdict (``metrics.encounters``: CPA in metres and its
        time, the encounter and rule at first risk, compliance and why, the ship-domain intrusion), else None."""
        e = self.result["metrics"].get("encounters")
        return None if e is None else [dict(x) for x in e]

    def with_traffic(self, targets: Any, rules: Any) -> Route:
        """This timed route among ``targets`` (:class:`usvnav.traffic.Targets`, px and px/s): per-step ``t_s``,
        the targets' paths and every target judged by ``rules`` (metres;
        :func:`usvnav.traffic.report.with_traffic`)."""
        from usvnav.traffic.report import with_traffic

        if self.times_s is None:
            raise MapError("a route among traffic needs times: time it first (timed, on a map with a scale)")
        return Route(with_traffic(self.result, self.grid, targets, rules), self.grid, self.mission)

    def trajectory(self, vessel: str | None = None, dt_s: float = 1.0) -> Any:
        """The route as a trajectory ``vessel`` (default: the plan's, else the Otter) can follow: corners rounded
        into arcs it can turn, sampled every ``dt_s`` s at the route's speed
        (:class:`usvnav.planners.trajectory.Trajectory`; a map with a scale)."""
        from usvnav.maps.margin import MarginMap
        from usvnav.planners.trajectory import trajectory
        from usvnav.sea.vessel import VESSELS

        if not self.grid.has_scale:
            raise MapError(f"a trajectory in seconds needs a map with a scale in metres; {self.grid.name!r} has none")
        if not self.success:
            raise MapError(f"the {self.method} route does not arrive ({self.outcome}): no trajectory to follow")
        model = VESSELS[vessel or (self.result.get("trajectory") or {}).get("vessel") or "otter"]
        margin = self.margin
        keep = MarginMap.build(self.grid, float(margin["clearance_px"])) if margin else None
        speed = float(self.result.get("speed_mps") or model.speed_mps)
        exempt = (margin["leaves_margin_px"], margin["enters_margin_px"]) if margin else (0.0, 0.0)
        return trajectory(self.grid, self.path_px[:, :2], model, speed, keep, dt_s, float(self.mission.start[2]),
                          exempt)  # fmt: skip

    def with_trajectory(self, vessel: str | None = None) -> Route:
        """This route with ``metrics.trajectory``: the smoothed trajectory checked against the margin and sailed by
        the vessel model (:func:`usvnav.planners.trajectory.trajectory_report`)."""
        from usvnav.planners.trajectory import trajectory_report
        from usvnav.sea.vessel import VESSELS

        result = json.loads(json.dumps(self.result))
        model = VESSELS[vessel or "otter"]
        result["trajectory"] = trajectory_report(self.grid, self.trajectory(model.name), model)
        return Route(result, self.grid, self.mission)

    def to_trajectory_csv(self, path: str | Path | None = None, dt_s: float = 1.0) -> str:
        """The trajectory (:meth:`trajectory`) as CSV, one row every ``dt_s`` s: ``t_s``, ``lat``, ``lon`` (a
        georeferenced map), ``x_m``, ``y_m``, ``heading_true_deg`` (grid north on a map without a georeference:
        ``heading_grid_deg``) and ``speed_mps``; written to ``path`` if given."""
        import csv
        import io

        traj = self.trajectory(dt_s=dt_s)
        mpp = self.grid.metres_per_px
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        geo = self.lat_lon is not None and self.grid.georef is not None
        w.writerow(["t_s", *(["lat", "lon"] if geo else []), "x_m", "y_m",
                    "heading_true_deg" if geo else "heading_grid_deg", "speed_mps"])  # fmt: skip
        x, y = traj.xy[:, 0], traj.xy[:, 1]
        if geo:
            from usvnav.maps.harbour import Georef

            g = Georef(self.grid.georef or {}, self.grid.height)
            lon, lat = g.px_to_lonlat(x, y)
            heading = g.true_bearing(x, y, traj.heading)
        else:
            heading = np.mod(90.0 - np.degrees(traj.heading), 360.0)
        for i in range(len(traj.t_s)):
            geo_cols = [f"{lat[i]:.8f}", f"{lon[i]:.8f}"] if geo else []
            w.writerow([f"{traj.t_s[i]:.2f}", *geo_cols, f"{x[i] * mpp:.2f}", f"{y[i] * mpp:.2f}",
                        f"{heading[i]:.3f}", f"{traj.speed_mps:g}"])  # fmt: skip
        text = buf.getvalue()
        if path is not None:
            atomic_write_bytes(Path(path), text.encode())
        return text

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
        text = qgc_wpl(self.lat_lon.tolist(), speed_mps if speed_mps is not None else self.result.get("speed_mps"))
        if path is not None:
            atomic_write_bytes(Path(path), text.encode())
        return text

    def to_gpx(self, path: str | Path | None = None, depart: Any = None) -> str:
        """The route as GPX 1.1 (a ``rte`` of route points with their true courses; times from a ``depart``
        datetime, UTC, for a timed route): what chart plotters and OpenCPN import. Needs a georeference."""
        from usvnav.evaluation.export import gpx_route

        if not self.success:
            raise MapError(f"the {self.method} route does not arrive ({self.outcome}): no route to hand to a vehicle")
        text = gpx_route(self.result, depart=depart)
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
        """The route on its chart as a figure file (PNG, PDF, SVG by the suffix): coloured by clearance, the margin
        shaded, start and goal marked, latitude/longitude or km axes, a scale bar and a north arrow."""
        from usvnav.evaluation.plots import plot_route

        plot_route(self.grid, self.result, path, title=title or f"{self.result['map']}: {self.method}")
        return Path(path)

    def summary(self) -> str:
        """One line a user reads: outcome, length against the geodesic, clearance, and the planner's costs."""
        m = self.result["metrics"]
        if not self.success:
            return f"{self.method} on {self.result['map']}: {self.outcome}"
        if m.get("note") == ALREADY_THERE:
            return f"{self.method} on {self.result['map']}: success, {ALREADY_THERE} (0 steps, path 0 px)"
        return (
            self._summary(m) + self._margin_text() + self._time_text() + self._trajectory_text() + self._traffic_text()
        )

    def _traffic_text(self) -> str:
        tr = self.result["metrics"].get("traffic")
        if tr is None:
            return ""
        n, closest = tr["targets"], tr["min_cpa_m"]
        near = f", closest approach {closest:.0f} m" if closest is not None and np.isfinite(closest) else ""
        rules = (
            f"rules kept with {tr['complied']} of {tr['judged']} met" if tr["judged"] else "no risk of collision met"
        )
        return (f"; among {n} target{'s' if n != 1 else ''}{near}, {tr['domain_intrusions']} domain intrusions "
                f"({tr['rules']['domain_radius']:g} m), {rules}")  # fmt: skip

    def _trajectory_text(self) -> str:
        tr = self.result.get("trajectory")
        if tr is None:
            return ""
        sailed = tr["sailed"]
        turns = f"arcs of {tr['least_radius_m']:.0f} m or wider" if tr["least_radius_m"] else "no corner"
        if not tr["turnable"]:
            turns += f", TIGHTER than its {tr['tightest_turn_m']:.0f} m turn"
        keeps = "keeping the margin" if tr["keeps_margin"] else "NOT keeping the margin"
        return (
            f"; {tr['vessel']} trajectory ({turns}, {keeps}) sailed within {sailed['cross_track_max_m']:.1f} m of it, "
            f"arriving at {sailed['arrival_over_eta']:.3f} x its ETA"
        )

    def _margin_text(self) -> str:
        m = self.margin
        if m is None:
            return ""
        unit, scale = ("m", self.grid.metres_per_px) if self.grid.has_scale else ("px", 1.0)
        text = f"; keeps {m['clearance_px'] * scale:.{0 if unit == 'm' else 1}f} {unit} from land"
        if m["leaves_margin_px"]:
            text += f", leaving the margin in {m['leaves_margin_px'] * scale:.1f} {unit} from the start"
        if m["enters_margin_px"]:
            text += f", entering it {m['enters_margin_px'] * scale:.1f} {unit} before the goal"
        return text

    def _time_text(self) -> str:
        if self.method == "time-optimal" or "speed_mps" not in self.result:
            return ""
        return f"; {self.result['metrics']['duration_s'] / 60:.1f} min at {self.result['speed_mps']:g} m/s"

    def _summary(self, m: dict[str, Any]) -> str:
        if self.method == "rl":
            return self._rl_summary(m)
        if self.method == "time-optimal":
            return self._time_optimal_summary(m)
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


def margin_outcome(result: dict[str, Any], grid: OccupancyGrid, mm: Any) -> dict[str, Any]:
    """The plan JSON ``result`` judged against the margin ``mm`` (a
    :class:`usvnav.planners.clearance.MarginMission`, None: no margin, ``result`` unchanged): the exact
    clearance kept between leaving and entering the margin (``metrics.margin``), the arrival refused where it is
    short of the margin, and the reason of a failure that the margin causes."""
    if mm is None:
        return result
    from usvnav.planners.clearance import length_text, margin_report, no_margin_reason
    from usvnav.planners.common import polyline_collides

    pts = np.asarray(result["vessels"][0]["path"], np.float64)[:, :2]
    arrived = bool(result["success"])  # the planner's own verdict: the legs in the margin are on its route then
    report: dict[str, Any] = margin_report(mm, grid, pts, arrived)
    m = result["metrics"]
    geodesic = m.get("geodesic_px")
    if geodesic and np.isfinite(geodesic) and m.get("path_length_px") is not None:  # both from where it left
        inner = m["path_length_px"] - report["leaves_margin_px"] - report["enters_margin_px"]
        m["ratio_to_geodesic"] = inner / geodesic
    if grid.has_scale:
        report.update({k.replace("_px", "_m"): (None if v is None else v * grid.metres_per_px)
                       for k, v in list(report.items())})  # fmt: skip
    result["metrics"]["margin"] = report
    kept = report["clearance_kept_px"]
    collision = polyline_collides(grid, pts)  # an rl vessel's own "collision" is with the margin
    result["collision"] = collision
    if arrived and report["enters_margin_px"] and polyline_collides(grid, pts[-2:]):
        result["success"] = False
        m["reason"] = "the way from water keeping the margin into the goal crosses land"
    elif arrived and (collision or kept is None or kept < mm.clearance_px - 1e-9):
        result["success"] = False
        m["reason"] = f"the route comes within {length_text(grid, kept or 0.0)} of land"
    if not result["success"] and not collision and "reason" not in m:
        reason = no_margin_reason(grid, mm.inner, mm.clearance_px)  # from where the vessel leaves the margin
        if reason is not None:
            result["metrics"]["reason"] = reason
        elif result["method"] == "rl":
            result["metrics"]["reason"] = (
                f"no arrival keeping {length_text(grid, mm.clearance_px)} from land (the policy ran into the margin "
                "or out of steps; a route keeping it exists: try fmm or a longer lookahead)"
            )
    return result


def failed_route(grid: OccupancyGrid, mission: Scenario, name: str, method: str, reason: str) -> Route:
    """A route that does not start: the mission's start alone, with ``reason``."""
    from usvnav.evaluation.export import add_lat_lon

    result = {
        "map": name, "kind": "plan", "method": method, "goal": list(mission.goal), "goal_half": mission.goal_half,
        "success": False, "collision": False, "steps": 0,
        "vessels": [{"name": "usv", "path": [[float(v) for v in mission.start]]}],
        "metrics": {"method": method, "reason": reason, "path_length_px": 0.0, "min_clearance_px": float("nan"),
                    "planning_s": 0.0},
    }  # fmt: skip
    return Route(add_lat_lon(result, grid), grid, mission)


def arrived_route(grid: OccupancyGrid, mission: Scenario, name: str, method: str) -> Route:
    """The route of a mission whose start lies inside its goal area (a start equal to the goal among them): the
    vessel is already there. Success with no move: the path is the start alone, its length and the geodesic 0,
    and the ratio of the two undefined (``null``), as is a heading change."""
    from usvnav.evaluation.export import add_lat_lon
    from usvnav.maps.margin import route_clearance

    start = [float(v) for v in mission.start]
    clearance = route_clearance(grid, np.asarray([start[:2]], np.float64))
    result = {
        "map": name, "kind": "plan", "method": method, "goal": list(mission.goal), "goal_half": mission.goal_half,
        "success": True, "collision": False, "steps": 0,
        "vessels": [{"name": "usv", "path": [start]}],
        "metrics": {"method": method, "note": ALREADY_THERE, "path_length_px": 0.0, "geodesic_px": 0.0,
                    "ratio_to_geodesic": None, "min_clearance_px": clearance, "planning_s": 0.0},
    }  # fmt: skip
    return Route(add_lat_lon(result, grid), grid, mission)


ALREADY_THERE = "the start is inside the goal area: no move is needed"
"""The note of :func:`arrived_route`."""
