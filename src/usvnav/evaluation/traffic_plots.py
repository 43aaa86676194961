"""Figures of encounters: the own routes and the targets' tracks with time ticks, the ship domain drawn at each
target's closest approach, a north arrow and a scale bar (:func:`plot_encounter`); and the same encounter
animated (:func:`animate_encounter`, a GIF through matplotlib's Pillow writer). Positions in metres, x east, y
north."""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from usvnav.evaluation.plots import save_figure  # noqa: E402
from usvnav.io import atomic_write_bytes  # noqa: E402
from usvnav.traffic.targets import Targets  # noqa: E402

OWN_COLOURS = ("red", "tab:blue", "tab:green")
Track = tuple[np.ndarray, np.ndarray]
"""``(t_s (T,), xy_m (T, 2))``."""


def _at(track: Track, t: np.ndarray) -> np.ndarray:
    ts, xy = track
    return np.stack([np.interp(t, ts, xy[:, 0]), np.interp(t, ts, xy[:, 1])], axis=-1)


def _chart_marks(ax: Any, span: float) -> None:
    """A north arrow and a scale bar of a round length near a fifth of ``span`` (m)."""
    bar = 10 ** np.floor(np.log10(span / 5))
    bar *= 5 if span / 5 / bar >= 5 else 2 if span / 5 / bar >= 2 else 1
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    bx, by = x0 + 0.05 * (x1 - x0), y0 + 0.05 * (y1 - y0)
    ax.plot([bx, bx + bar], [by, by], color="k", lw=3)
    ax.text(bx + bar / 2, by + 0.015 * (y1 - y0), f"{bar:g} m", ha="center", va="bottom", fontsize=8)
    nx, ny = x1 - 0.06 * (x1 - x0), y1 - 0.14 * (y1 - y0)
    ax.annotate("N", xy=(nx, ny + 0.08 * (y1 - y0)), xytext=(nx, ny), ha="center", fontsize=9,
                arrowprops={"arrowstyle": "-|>", "color": "k"})  # fmt: skip


def plot_encounter(
    path: str | Path, own: Mapping[str, Track], targets: Targets, domain_m: float, title: str = "",
    tick_s: float = 60.0, cpa_t_s: Mapping[str, float] | None = None,
) -> None:  # fmt: skip
    """The routes ``own`` (label -> track) and the targets over the routes' time, a tick every ``tick_s`` s along
    each (every other one labelled), the ship domain of ``domain_m`` round the first route at each target's
    closest approach (``cpa_t_s``: target id -> time); beside it every route's distance to every target over time
    against the domain."""
    fig, (ax, dist) = plt.subplots(1, 2, figsize=(11.5, 6.0), gridspec_kw={"width_ratios": [1.25, 1]})
    t_end = max(float(tr[0][-1]) for tr in own.values())
    ticks = np.arange(0.0, t_end + 1e-9, tick_s)
    times = np.linspace(0.0, t_end, 400)
    tp = targets.positions(times)
    for k, ident in enumerate(targets.ids):
        on = np.isfinite(tp[k, :, 0])
        ax.plot(tp[k, on, 0], tp[k, on, 1], color="0.4", lw=1.2)
        q = targets.positions(ticks)[k]
        ax.plot(q[:, 0], q[:, 1], "o", color="0.4", ms=2.5)
        first = np.flatnonzero(on)[:1]
        if first.size:
            ax.annotate(ident, tp[k, first[0]], fontsize=8, color="0.3")
    for c, (label, track) in zip(OWN_COLOURS, own.items(), strict=False):
        ax.plot(track[1][:, 0], track[1][:, 1], color=c, lw=1.6, label=label)
        q = _at(track, ticks[ticks <= track[0][-1]])
        ax.plot(q[:, 0], q[:, 1], "o", color=c, ms=2.5)
        for tk, p in zip(ticks[::2], q[::2], strict=False):
            ax.annotate(f"{tk:.0f} s", p, fontsize=6, color=c, xytext=(3, -6), textcoords="offset points")
    first_route = next(iter(own.values()))
    for k, ident in enumerate(targets.ids):
        when = (cpa_t_s or {}).get(ident)
        if when is None or not np.isfinite(when):
            continue
        p = _at(first_route, np.array([when]))[0]
        ax.add_patch(plt.Circle(p, domain_m, fill=False, ls="--", color=OWN_COLOURS[0], lw=0.9))
        ax.plot(*targets.positions(when)[k, 0], "x", color="0.2", ms=6)
    ax.set_aspect("equal")
    ax.set_xlabel("east, m")
    ax.set_ylabel("north, m")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    x0, x1 = ax.get_xlim()
    _chart_marks(ax, x1 - x0)
    _distances(dist, own, targets, domain_m)
    save_figure(fig, path)


def _distances(ax: Any, own: Mapping[str, Track], targets: Targets, domain_m: float) -> None:
    """Each route's distance to each target over time (a line style per target), the domain shaded."""
    styles = ("-", "--", ":", "-.")
    for c, (label, track) in zip(OWN_COLOURS, own.items(), strict=False):
        t = np.linspace(0.0, float(track[0][-1]), 600)
        d = np.linalg.norm(targets.positions(t) - _at(track, t)[None], axis=-1)
        for k, ident in enumerate(targets.ids):
            ax.plot(t, d[k], color=c, ls=styles[k % len(styles)], lw=1.2, label=f"{label} to {ident}")
    ax.axhspan(0.0, domain_m, color="red", alpha=0.12, label=f"ship domain {domain_m:g} m")
    ax.set_yscale("log")
    ax.set_ylim(bottom=max(1.0, domain_m / 5))
    ax.set_xlabel("time, s")
    ax.set_ylabel("distance, m")
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3, which="both")


def animate_encounter(
    path: str | Path, own: Mapping[str, Track], targets: Targets, domain_m: float, title: str = "",
    frame_s: float = 10.0, fps: int = 12,
) -> None:  # fmt: skip
    """The encounter as a GIF: every ``frame_s`` s of it one frame, the own vessels with their ship domains and the
    targets where they are then, their wakes behind them."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    t_end = max(float(tr[0][-1]) for tr in own.values())
    frames = np.arange(0.0, t_end + frame_s, frame_s)
    fig, ax = plt.subplots(figsize=(5, 5))
    everything = np.concatenate([tr[1] for tr in own.values()] + [targets.positions(frames)[k] for k in
                                                                   range(len(targets.ids))])  # fmt: skip
    everything = everything[np.isfinite(everything[:, 0])]
    lo, hi = everything.min(axis=0) - 3 * domain_m, everything.max(axis=0) + 3 * domain_m
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    wakes = [ax.plot([], [], color=c, lw=1.2, label=label)[0] for c, label in zip(OWN_COLOURS, own, strict=False)]
    domains = [
        ax.add_patch(plt.Circle((0, 0), domain_m, fill=False, color=c, ls="--")) for c in OWN_COLOURS[: len(own)]
    ]
    others = [ax.plot([], [], color="0.4", lw=1.0)[0] for _ in targets.ids]
    heads = ax.plot([], [], "s", color="0.2", ms=4)[0]
    clock = ax.text(0.02, 0.96, "", transform=ax.transAxes, fontsize=8, va="top")
    ax.legend(loc="lower right", fontsize=7)

    def draw(t: float) -> list[Any]:
        for line, circle, track in zip(wakes, domains, own.values(), strict=False):
            ts, xy = track
            seen = ts <= t
            now = _at(track, np.array([t]))[0]
            line.set_data(np.append(xy[seen, 0], now[0]), np.append(xy[seen, 1], now[1]))
            circle.center = (float(now[0]), float(now[1]))
        past = frames[frames <= t]
        q = targets.positions(past)
        for k, line in enumerate(others):
            line.set_data(q[k, :, 0], q[k, :, 1])
        heads.set_data(q[:, -1, 0], q[:, -1, 1])
        clock.set_text(f"t = {t:.0f} s")
        return [*wakes, *domains, *others, heads, clock]

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "encounter.gif"
        anim.save(out, writer=PillowWriter(fps=fps))
        atomic_write_bytes(Path(path), out.read_bytes())
    plt.close(fig)
