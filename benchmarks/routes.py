"""The trajectories of safe routes, sailed: every harbour preset's own mission planned by each planner with a safety
margin, turned into the trajectory an Otter can follow (arcs it can turn, 1 s samples), and sailed by the Otter's
model (``usvnav.planners.trajectory``). Per route: the margin kept (the route, the trajectory and the track
sailed, by the exact clearance), the least arc radius against the Otter's tightest turn, the largest cross-track
error and the arrival time against the trajectory's ETA.

    python benchmarks/routes.py [--clearance-m 25] [--out docs/results/routes_trajectories.txt]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import usvnav
from usvnav.machine import cpu_model
from usvnav.maps.margin import route_clearance
from usvnav.planners.trajectory import sail_trajectory, turn_radius_m
from usvnav.sea.vessel import VESSELS

HARBOURS = ("portsmouth", "plymouth", "poole", "falmouth", "milford-haven")
METHODS = ("rl", "fmm", "astar")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--clearance-m", type=float, default=25.0)
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    otter = VESSELS["otter"]
    lines = [
        f"own missions of the harbour presets, {args.clearance_m:g} m margin, Otter at 3 m/s "
        f"(tightest turn {turn_radius_m(otter, 3.0):.1f} m)",
        "",
        "| harbour | planner | route keeps (m) | trajectory keeps (m) | least arc (m) | sailed keeps (m) | "
        "cross-track max (m) | arrival / ETA | ETA (min) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    tick = time.perf_counter()
    for name in HARBOURS:
        for method in METHODS:
            route = usvnav.plan(name, method=method, clearance_m=args.clearance_m)
            if not route.success:
                lines.append(f"| {name} | {method} | {route.outcome} | | | | | | |")
                continue
            grid, mpp = route.grid, route.grid.metres_per_px
            traj = route.trajectory()
            sailed = sail_trajectory(grid, traj, otter)
            lines.append(
                f"| {name} | {method} | {route.min_clearance_m:.1f} | {traj.min_clearance_px * mpp:.1f} | "
                f"{traj.radius_m:.1f} | {route_clearance(grid, sailed['track']) * mpp:.1f} | "
                f"{sailed['cross_track_max_m']:.2f} | {sailed['arrival_over_eta']:.4f} | {traj.eta_s / 60:.1f} |"
            )
    lines += ["", f"{time.perf_counter() - tick:.0f} s in all on {cpu_model()}"]
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
