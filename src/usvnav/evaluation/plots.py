"""Figures from run artefacts (``metrics.csv``, trajectory JSON) and maps. Never touches the agent.

Colours follow the paper: obstacles black, the single vessel's steps as red dots on a black line, the goal point a
red square inside the yellow goal area; in formations the leader is red and the followers blue and yellow.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # figures are files; never open a window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

from usvnav.io import atomic_write_bytes  # noqa: E402
from usvnav.maps.grid import OccupancyGrid  # noqa: E402
from usvnav.training import runs  # noqa: E402

_MAP_CMAP = ListedColormap(["white", "black"])
VESSEL_COLOURS = ("red", "tab:blue", "gold")


def save_figure(fig: Any, path: str | Path) -> None:
    """Write ``fig`` to ``path`` atomically in the format its suffix names (PNG by default), and close it."""
    _save(fig, path)


def _save(fig: Any, path: str | Path) -> None:
    import io

    buf = io.BytesIO()
    suffix = Path(path).suffix.lstrip(".").lower() or "png"
    fig.savefig(buf, format=suffix, dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(Path(path), buf.getvalue())


def draw_map(
    ax: Axes, grid: OccupancyGrid, goal: Sequence[float] | None = None, goal_half: float | None = None
) -> None:
    """Obstacles black on white, y up (``origin="lower"``), goal area yellow with the goal point a red square."""
    ax.imshow(
        grid.occ,
        origin="lower",
        cmap=_MAP_CMAP,
        vmin=0,
        vmax=1,
        interpolation="nearest",
        extent=(0, grid.width, 0, grid.height),
    )
    if goal is not None and goal_half is not None:
        ax.add_patch(
            plt.Rectangle(
                (goal[0] - goal_half, goal[1] - goal_half),
                2 * goal_half,
                2 * goal_half,
                color="yellow",
                alpha=0.9,
                zorder=2,
            )
        )
        ax.plot(goal[0], goal[1], "s", color="red", markersize=6, zorder=3)
    ax.set_xlim(0, grid.width)
    ax.set_ylim(0, grid.height)
    ax.set_aspect("equal")
    ax.set_xlabel("x (px)")
    ax.set_ylabel("y (px)")


def plot_map(grid: OccupancyGrid, path: str | Path, title: str | None = None, current: Any = None, t: float = 0.0
             ) -> None:  # fmt: skip
    """The map with its scenario's start (red dot) and goal area, and a current field at time ``t`` s if given."""
    fig, ax = plt.subplots(figsize=(6.2, 5.5) if current is not None else (5.5, 5.5))
    s = grid.scenario
    draw_map(ax, grid, s.goal if s else None, s.goal_half if s else None)
    draw_current(ax, grid, current, t)
    if s is not None:
        ax.plot(s.start[0], s.start[1], "o", color="red", markersize=7, zorder=4)
    ax.set_title(title or grid.name)
    _save(fig, path)


def draw_trajectories(ax: Axes, grid: OccupancyGrid, rollout: dict[str, Any], title: str | None = None) -> None:
    """One path per vessel of ``rollout["vessels"]`` (eval JSON shape) on the map; formations get the triangle
    every few steps, leader red, followers blue and yellow (paper Figs. 10, 12, 14)."""
    draw_map(ax, grid, rollout.get("goal"), rollout.get("goal_half"))
    sea = rollout.get("sea") or {}
    if sea.get("current") or sea.get("wind"):
        from usvnav.sea.currents import parse_current

        draw_current(ax, grid, parse_current(sea.get("current"), grid, sea.get("wind")))
    vessels = rollout["vessels"]
    single = len(vessels) == 1
    for i, v in enumerate(vessels):
        p = np.asarray(v["path"], dtype=float)
        colour = VESSEL_COLOURS[i % len(VESSEL_COLOURS)]
        line = np.asarray(v["track"], dtype=float) if "track" in v else p  # the ground track where not straight
        ax.plot(line[:, 0], line[:, 1], "-", color="black" if single else colour, linewidth=1.2, zorder=4)
        if not single:
            ax.plot(p[-1, 0], p[-1, 1], "o", color=colour, markersize=6, markeredgecolor="black", zorder=6)
        ax.plot(p[:, 0], p[:, 1], "o", color="red" if single else colour, markersize=3.5, zorder=5, label=v.get("name"))
    if len(vessels) == 3:
        # The triangle every few steps (paper Fig. 12 / 14), thin grey.
        paths = [np.asarray(v["path"], dtype=float) for v in vessels]
        n = min(len(p) for p in paths)
        every = max(n // 12, 1)
        for t in range(0, n, every):
            tri = np.array([p[t, :2] for p in paths] + [paths[0][t, :2]])
            ax.plot(tri[:, 0], tri[:, 1], "-", color="0.45", linewidth=0.7, zorder=3)
    if not single:
        ax.legend(loc="upper right", fontsize=8)
    outcome = "success" if rollout.get("success") else ("collision" if rollout.get("collision") else "no arrival")
    steps = f"{outcome} in {rollout.get('steps')} steps"
    ax.set_title(f"{title}: {steps}" if title else f"{rollout.get('map', grid.name)}: {steps}")


def draw_current(ax: Axes, grid: OccupancyGrid, field: Any, t: float = 0.0, colorbar: bool = True) -> None:
    """A current field under the paths: its speed (m/s) shaded over the water and streamlines, at time ``t``."""
    if field is None:
        return
    u, v = field.sample_grid(grid, t)
    speed = np.where(grid.occ, np.nan, np.hypot(u, v))
    im = ax.imshow(speed, origin="lower", cmap="Blues", alpha=0.55, zorder=1, vmin=0.0,
                   extent=(0, grid.width, 0, grid.height))  # fmt: skip
    xs, ys = np.arange(grid.width) + 0.5, np.arange(grid.height) + 0.5
    uu, vv = np.where(grid.occ, np.nan, u), np.where(grid.occ, np.nan, v)
    if np.nanmax(speed) > 0:
        ax.streamplot(xs, ys, uu, vv, density=1.2, color="0.35", linewidth=0.5, arrowsize=0.6, zorder=2)
    ax.set_xlim(0, grid.width)
    ax.set_ylim(0, grid.height)
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.02, label="current (m/s)")


def plot_trajectories(grid: OccupancyGrid, rollout: dict[str, Any], path: str | Path, title: str | None = None) -> None:
    """Trajectory figure of one rollout (see :func:`draw_trajectories`)."""
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    draw_trajectories(ax, grid, rollout)
    if title:
        ax.set_title(title)
    _save(fig, path)


def plot_trajectory_grid(
    panels: Sequence[tuple[OccupancyGrid, dict[str, Any], str]], path: str | Path, ncols: int = 4
) -> None:
    """Several rollouts side by side, e.g. fixed over flexible per map: ``(map, eval JSON, panel title)``."""
    nrows = -(-len(panels) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 4.6 * nrows), squeeze=False)
    for ax in axes.ravel()[len(panels) :]:
        ax.axis("off")
    for ax, (grid, rollout, title) in zip(axes.ravel(), panels):
        draw_trajectories(ax, grid, rollout, title)
    fig.tight_layout()
    _save(fig, path)


def read_metrics(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a ``metrics.csv`` as float arrays (none for a run with no finished episode yet); a malformed
    file is a :class:`usvnav.training.runs.RunError` naming the line."""
    m = runs.read_metrics(Path(path))
    return m if m["episode"].size else {}


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` values (shorter at the start, so the curve starts at episode 1)."""
    c = np.cumsum(np.insert(np.asarray(x, float), 0, 0.0))
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(idx - window, 0)
    result: np.ndarray = (c[idx] - c[lo]) / (idx - lo)
    return result


def plot_training_curve(
    metrics_csv: str | Path, path: str | Path, window: int = 1000, title: str | None = None
) -> None:
    """Episode return and its moving average (paper Fig. 11: window 1000 episodes), plus the success rate."""
    m = read_metrics(metrics_csv)
    fig, ax = plt.subplots(figsize=(7, 4))
    if m:
        ep = m["episode"]
        w = int(min(window, max(ep.size, 1)))
        ax.plot(ep, m["return"], color="0.75", linewidth=0.5, label="episode return")
        ax.plot(ep, moving_average(m["return"], w), color="tab:blue", linewidth=1.8, label=f"moving average ({w})")
        ax2 = ax.twinx()
        ax2.plot(ep, moving_average(m["success"], w), color="tab:green", linewidth=1.2, label="success rate")
        ax2.set_ylim(-0.02, 1.02)
        ax2.set_ylabel("success rate (moving average)")
        lines = ax.get_legend_handles_labels()
        lines2 = ax2.get_legend_handles_labels()
        ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="lower right", fontsize=8)
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax.set_title(title or "training")
    _save(fig, path)


def plot_pair_distances(rollout: dict[str, Any], path: str | Path, title: str | None = None) -> None:
    """Formation pair distances over time against their allowed ranges (paper Fig. 13 / 15)."""
    m = rollout["metrics"]
    widths = m.get("narrows", {}).get("passage_width_px")
    threshold = m.get("narrows", {}).get("threshold_px")
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    for ax, (name, d), colour in zip(axes, m["pair_distance_px"].items(), ("tab:red", "tab:purple", "tab:blue")):
        lo, hi = m["pair_range_px"][name]
        ax.axhspan(lo, hi, color="tab:green", alpha=0.15, label="allowed range")
        if widths is not None and threshold is not None:
            inside = [t for t, w in enumerate(widths) if w < threshold]
            for k, t in enumerate(inside):  # steps where the water across the track is narrower than D3 max
                ax.axvspan(t - 0.5, t + 0.5, color="0.6", alpha=0.25, lw=0, label="narrows" if k == 0 else None)
        ax.plot(np.arange(len(d)), d, "-o", color=colour, markersize=2.5, linewidth=1.2, label=name)
        ax.set_ylabel("px")
        ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("step")
    frac = m["fraction_steps_all_pairs_in_range"]
    axes[0].set_title(title or f"pair distances ({rollout.get('mode')} shape): all in range on {frac:.0%} of steps")
    _save(fig, path)


def write_joint_actions_csv(rollout: dict[str, Any], path: str | Path) -> None:
    """The per-step joint actions (paper Table 3) as CSV."""
    import io

    rows = rollout["metrics"]["joint_actions"]
    buf = io.StringIO()
    cols = ["step", "joint_action", "paper_index", "leader_deg", "follower_1_deg", "follower_2_deg"]
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_bytes(Path(path), buf.getvalue().encode())


def plot_bench(results: dict[str, Any], path: str | Path) -> None:
    """A bench suite at a glance: per method the share of missions that arrived, collided and timed out, and the
    distribution of path length over the geodesic of those that arrived."""
    summary, rows = results["summary"], results["missions"]
    methods = list(summary)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    bottom = np.zeros(len(methods))
    for key, colour in (("success", "tab:green"), ("collision", "tab:red"), ("timeout", "tab:grey")):
        share = np.array([summary[m][key] for m in methods])
        ax1.bar(methods, share, bottom=bottom, color=colour, label={"success": "arrived"}.get(key, key))
        bottom += share
    ax1.set_ylim(0, 1)
    ax1.set_ylabel("share of missions")
    ax1.legend(loc="lower right", fontsize=8)
    ratios = [
        [r["ratio"] for r in rows if r["method"] == m and r["success"] and np.isfinite(r["ratio"])] for m in methods
    ]
    ax2.boxplot([r if r else [np.nan] for r in ratios], showfliers=False)
    ax2.set_xticks(range(1, len(methods) + 1), methods)
    ax2.axhline(1.15, color="tab:orange", lw=1, ls="--", label="1.15 x geodesic")
    ax2.set_ylabel("path length / geodesic (arrived)")
    ax2.legend(fontsize=8)
    fig.suptitle(f"usvnav bench {results['suite']} (n = {results['n']}, seed {results['seed']})")
    fig.tight_layout()
    _save(fig, path)


def plot_performance_profiles(profiles: dict[str, np.ndarray], path: str | Path) -> None:
    """Performance profiles (Agarwal et al. 2021): per group, the share of its seeds that solved within each
    number of env steps (``inf``: never solved; the curve then stays below 1)."""
    fig, ax = plt.subplots(figsize=(6, 4))
    finite = np.concatenate([v[np.isfinite(v)] for v in profiles.values()] + [np.zeros(1)])
    top = max(float(finite.max()), 1.0) * 1.05
    grid = np.linspace(0.0, top, 400)
    for name, steps in profiles.items():
        share = (steps[None, :] <= grid[:, None]).mean(axis=1) if steps.size else np.zeros_like(grid)
        ax.step(grid, share, where="post", label=f"{name} ({steps.size} seeds)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("env steps to solve")
    ax.set_ylabel("share of seeds solved")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    _save(fig, path)


def plot_route(grid: OccupancyGrid, result: dict[str, Any], path: str | Path, title: str | None = None) -> None:
    """A planned route as a skipper reads it (:func:`draw_chart`)."""
    fig, ax = plt.subplots(figsize=(6.6, 5.6))
    draw_chart(ax, grid, result)
    ax.set_title(title or f"{result.get('map', grid.name)}: {result.get('method', '')}")
    _save(fig, path)


def draw_chart(ax: Axes, grid: OccupancyGrid, result: dict[str, Any]) -> None:
    """The route of a plan JSON on its chart: land black, the safety margin shaded, the route coloured by its exact
    clearance from land (metres on a map with a scale), the start a green dot with an arrow along its heading and
    the goal area yellow with a star; axes in km (latitude and longitude on a georeferenced map), a scale bar and
    a north arrow (true north)."""
    from matplotlib.collections import LineCollection

    from usvnav.maps.margin import segment_clearances

    draw_map(ax, grid, result.get("goal"), result.get("goal_half"))
    margin = (result.get("metrics") or {}).get("margin")
    if margin and margin.get("clearance_px"):
        from usvnav.maps.margin import MarginMap

        zone = MarginMap.build(grid, float(margin["clearance_px"])).occ
        shade = np.where(zone & ~np.kron(grid.occ, np.ones((zone.shape[0] // grid.height,) * 2, bool)), 1.0, np.nan)
        ax.imshow(shade, origin="lower", cmap=ListedColormap(["orange"]), alpha=0.45, interpolation="nearest",
                  extent=(0, grid.width, 0, grid.height), zorder=1)  # fmt: skip
    p = np.asarray(result["vessels"][0]["path"], np.float64)
    scale = grid.metres_per_px if grid.has_scale else 1.0
    if len(p) > 1:
        clear = segment_clearances(grid, p[:, :2]) * scale
        segments = list(np.stack([p[:-1, :2], p[1:, :2]], axis=1))
        lines = LineCollection(segments, array=clear, cmap="viridis", linewidths=2.2, zorder=5)
        ax.add_collection(lines)
        unit = "m" if grid.has_scale else "px"
        ax.figure.colorbar(lines, ax=ax, fraction=0.046, pad=0.02, label=f"clearance from land ({unit})")
    x, y, phi = p[0]
    r = 0.05 * max(grid.width, grid.height)
    ax.annotate("", xy=(x + r * np.cos(phi), y + r * np.sin(phi)), xytext=(x, y), zorder=7,
                arrowprops={"arrowstyle": "-|>", "color": "green", "lw": 2.0})  # fmt: skip
    ax.plot(x, y, "o", color="limegreen", markersize=9, markeredgecolor="black", zorder=7, linestyle="none",
            label="start (arrow: heading)")  # fmt: skip
    goal = result.get("goal")
    if goal is not None:
        ax.plot(goal[0], goal[1], "*", color="red", markersize=13, markeredgecolor="black", zorder=7, label="goal")
    if result.get("targets"):
        _draw_targets(ax, result)
    ax.legend(loc="lower left", fontsize=8, framealpha=0.9)
    _chart_axes(ax, grid)


def _draw_targets(ax: Axes, result: dict[str, Any], labels: int = 6) -> None:
    """A plan's targets as simulated (grey, a dot at each own step) and the own vessel at the same times, about
    ``labels`` of the times written beside both, so who is where when can be read off."""
    own = np.asarray(result["vessels"][0]["path"], np.float64)
    t_own = np.asarray(result["vessels"][0]["t_s"], np.float64)
    every = max(1, len(t_own) // labels)
    for k in range(0, len(t_own), every):
        ax.annotate(f"{t_own[k]:.0f} s", own[k, :2], fontsize=6, xytext=(3, 3), textcoords="offset points", zorder=8)
    for n, target in enumerate(result["targets"]):
        q, t = np.asarray(target["path"], np.float64), np.asarray(target["t_s"], np.float64)
        if not len(q):
            continue
        ax.plot(q[:, 0], q[:, 1], "o--", color="0.35", markersize=2.5, lw=1.0, zorder=6,
                label="targets (a dot per own step)" if n == 0 else None)  # fmt: skip
        ax.annotate(str(target["id"]), q[0, :2], fontsize=7, color="0.2", xytext=(-4, 4), textcoords="offset points")
        for k in range(0, len(t), every):
            ax.annotate(f"{t[k]:.0f} s", q[k, :2], fontsize=6, color="0.3", xytext=(3, -7), textcoords="offset points")


def _chart_axes(ax: Axes, grid: OccupancyGrid) -> None:
    """Ticks in km from the south-west corner, or latitude / longitude along the left and bottom edges of a
    georeferenced map; a scale bar (matplotlib's ``AnchoredSizeBar``) and a north arrow where the map has a scale."""
    from matplotlib.ticker import FuncFormatter
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    if not grid.has_scale:
        return
    mpp = grid.metres_per_px
    geo = grid.georef is not None and "transform" in grid.georef
    if geo:
        from usvnav.maps.harbour import Georef

        g = Georef(grid.georef or {}, grid.height)
        ax.xaxis.set_major_formatter(
            FuncFormatter(lambda v, _: f"{float(g.px_to_lonlat(np.array([v]), np.array([0.0]))[0][0]):.3f}")
        )  # noqa: E501
        ax.yaxis.set_major_formatter(
            FuncFormatter(lambda v, _: f"{float(g.px_to_lonlat(np.array([0.0]), np.array([v]))[1][0]):.3f}")
        )  # noqa: E501
        ax.set_xlabel("longitude (deg E, along the south edge)")
        ax.set_ylabel("latitude (deg N, along the west edge)")
        north = float(g.true_bearing(np.array([grid.width / 2]), np.array([grid.height / 2]), np.array([np.pi / 2]))[0])
    else:
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v * mpp / 1000:g}"))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v * mpp / 1000:g}"))
        ax.set_xlabel("east (km)")
        ax.set_ylabel("north (km)")
        north = 0.0
    width_m = grid.width * mpp
    bar_m = float(10 ** np.floor(np.log10(width_m / 4)))
    bar_m *= 5 if width_m / 4 >= 5 * bar_m else (2 if width_m / 4 >= 2 * bar_m else 1)
    label = f"{bar_m / 1000:g} km" if bar_m >= 1000 else f"{bar_m:g} m"
    ax.add_artist(AnchoredSizeBar(ax.transData, bar_m / mpp, label, "lower right", pad=0.5, frameon=True,
                                  size_vertical=grid.height / 150))  # fmt: skip
    # true north: grid north turned by minus its own true bearing
    a = np.radians(90.0 + north)
    cx, cy, r = grid.width * 0.91, grid.height * 0.84, grid.height * 0.06
    ax.add_patch(plt.Circle((cx, cy), 1.7 * r, facecolor="white", edgecolor="black", alpha=0.9, zorder=7))
    ax.annotate("", xy=(cx + r * np.cos(a), cy + r * np.sin(a)), xytext=(cx - r * np.cos(a), cy - r * np.sin(a)),
                arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 1.5}, zorder=8)  # fmt: skip
    ax.text(cx + 1.4 * r * np.cos(a), cy + 1.4 * r * np.sin(a), "N", ha="center", va="center", fontsize=10,
            fontweight="bold", zorder=8)  # fmt: skip
