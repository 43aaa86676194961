"""What a plan among traffic says of it: per own step its time (``t_s``), every target's path as simulated at
those times (``targets``), and per target the judge's verdict (``metrics.encounters``), in metres and seconds.

The verdicts are :func:`usvnav.traffic.judge.judge`'s, computed afresh from the timed path and the targets alone
(nothing of the planner's own bookkeeping), so a plan can be re-judged from its JSON and must agree.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from typing import Any

import numpy as np

from usvnav.maps.grid import OccupancyGrid
from usvnav.traffic.judge import EncounterReport, Rules, judge
from usvnav.traffic.targets import Targets, heading_to_course


def encounter_json(r: EncounterReport) -> dict[str, Any]:
    """One target's verdict as the plan JSON's ``metrics.encounters`` holds it."""
    return {
        "target": r.target,
        "cpa_m": r.cpa if np.isfinite(r.cpa) else None,
        "cpa_t_s": r.cpa_t_s if np.isfinite(r.cpa_t_s) else None,
        "encounter": None if r.encounter is None else r.encounter.value,
        "rule": r.rule,
        "first_risk_t_s": r.first_risk_t_s,
        "bearing_deg": r.bearing_deg,
        "relative_course_deg": r.relative_course_deg,
        "complies": r.complies,
        "why": r.why,
        "domain_intruded": r.intruded,
        "collision": r.collided,
    }


def _target_paths(grid: OccupancyGrid, targets: Targets, t: np.ndarray) -> list[dict[str, Any]]:
    """Every target's simulated poses ``[x, y, heading_rad]`` (px, the path's convention) at the own times it is on
    the water, with ``lat_lon`` on a georeferenced map."""
    pos, vel = targets.positions(t), targets.velocities(t)
    out = []
    for k, ident in enumerate(targets.ids):
        on = np.isfinite(pos[k, :, 0])
        phi = np.arctan2(vel[k, on, 1], vel[k, on, 0])
        entry: dict[str, Any] = {
            "id": ident,
            "path": [[float(x), float(y), float(h)] for (x, y), h in zip(pos[k, on], phi, strict=True)],
            "t_s": [float(v) for v in t[on]],
        }
        if grid.georef is not None and on.any():
            from usvnav.maps.harbour import Georef

            lon, lat = Georef(grid.georef, grid.height).px_to_lonlat(pos[k, on, 0], pos[k, on, 1])
            entry["lat_lon"] = [[float(a), float(b)] for a, b in zip(lat, lon, strict=True)]
        out.append(entry)
    return out


def with_traffic(result: dict[str, Any], grid: OccupancyGrid, targets: Targets, rules: Rules) -> dict[str, Any]:
    """A copy of the timed plan JSON ``result`` (its own vessel's ``time_s``) with ``t_s``, ``targets``,
    ``metrics.encounters`` and ``metrics.traffic`` (the rules judged by and the totals); targets in px and px/s,
    ``rules`` in metres. A collision with a target makes the plan fail."""
    out = json.loads(json.dumps(result))
    v = out["vessels"][0]
    path = np.asarray(v["path"], np.float64)
    t = np.asarray(v["time_s"], np.float64)
    t = t - t[0]
    v["t_s"] = [float(x) for x in t]
    mpp = grid.metres_per_px
    reports: list[EncounterReport] = []
    if len(t) >= 2:
        reports = judge(t, path[:, :2] * mpp, targets.scaled(mpp), rules, float(heading_to_course(path[0, 2])))
    out["targets"] = _target_paths(grid, targets, t)
    m = out["metrics"]
    m["encounters"] = [encounter_json(r) for r in reports]
    m["traffic"] = {
        "rules": asdict(rules),
        "targets": len(targets.ids),
        "min_cpa_m": min((r.cpa for r in reports), default=None),
        "domain_intrusions": sum(r.intruded for r in reports),
        "collisions": sum(r.collided for r in reports),
        "complied": sum(r.complies is True for r in reports),
        "judged": sum(r.complies is not None for r in reports),
    }
    hit = next((r for r in reports if r.collided), None)
    if hit is not None:
        out["success"], out["collision"] = False, True
        m["reason"] = f"collides with target {hit.target} at t_s {hit.cpa_t_s:.0f} (CPA {hit.cpa:.1f} m)"
    return out
