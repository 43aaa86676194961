"""The README's figures of the sea (issue 16): Portsmouth's tidal stream at peak flood and peak ebb with the
time-optimal route of the map's own mission under each (and the calm-water one), and Rankine vortices on a paper
map.

    python benchmarks/sea_figures.py --out docs/figures
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/figures"))
    ap.add_argument("--peak", type=float, default=2.5, help="tidal peak in the entrance (m/s)")
    args = ap.parse_args()
    from usvnav.evaluation.plots import draw_current, draw_map
    from usvnav.maps import load_map, named_map
    from usvnav.planners.time_optimal import time_optimal_plan
    from usvnav.sea.currents import parse_current

    args.out.mkdir(parents=True, exist_ok=True)
    grid = load_map("portsmouth")
    calm = time_optimal_plan(grid, grid.scenario, None, 3.0)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.6))
    for ax, phase in zip(axes, ("flood", "ebb")):
        field = parse_current(f"tidal:{args.peak:g},{phase}", grid)
        plan = time_optimal_plan(grid, grid.scenario, field, 3.0)
        draw_map(ax, grid, grid.scenario.goal, grid.scenario.goal_half)
        draw_current(ax, grid, field)
        ax.plot(calm.points[:, 0], calm.points[:, 1], "--", color="0.3", lw=1.0, label="calm-water route")
        ax.plot(plan.points[:, 0], plan.points[:, 1], "-", color="red", lw=1.6, label="time-optimal route")
        ax.set_title(
            f"peak {phase} ({args.peak:g} m/s in the entrance): {plan.arrival_s / 60:.1f} min "
            f"(calm {calm.arrival_s / 60:.1f})",
            fontsize=10,
        )
        ax.legend(loc="lower left", fontsize=8)
    fig.suptitle("Portsmouth: potential-flow tidal stream, Otter USV at 3.0 m/s through the water")
    fig.tight_layout()
    fig.savefig(args.out / "sea-portsmouth-tide.png", dpi=110)
    plt.close(fig)

    grid = named_map("complex")
    field = parse_current("vortices:8,3", grid)
    plan = time_optimal_plan(grid, grid.scenario, field, 3.0)
    calm = time_optimal_plan(grid, grid.scenario, None, 3.0)
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    draw_map(ax, grid, grid.scenario.goal, grid.scenario.goal_half)
    draw_current(ax, grid, field)
    ax.plot(calm.points[:, 0], calm.points[:, 1], "--", color="0.3", lw=1.0, label="calm-water route")
    ax.plot(plan.points[:, 0], plan.points[:, 1], "-", color="red", lw=1.6, label="time-optimal route")
    ax.set_title(f"complex map, vortices:8,3: {plan.arrival_s:.0f} s (calm {calm.arrival_s:.0f} s)", fontsize=10)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "sea-vortices-complex.png", dpi=110)
    plt.close(fig)
    print(f"wrote {args.out}/sea-portsmouth-tide.png and {args.out}/sea-vortices-complex.png")


if __name__ == "__main__":
    main()
