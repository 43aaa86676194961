"""``usvnav reproduce``: the paper's experiments, with the classical baselines, as one report.

Every scenario of :mod:`usvnav.scenarios` is trained (or skipped when its run is complete: an interrupted report
resumes where it stopped, continuing a half-trained run from its checkpoint), evaluated greedily, and set beside
the fast-marching and grid planners on the same map. ``OUT/REPORT.md`` has one table per paper figure; each row
says what the paper reports and what usvnav measured. Figures go to ``OUT/figures``.
"""

from __future__ import annotations

import json
import shlex
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.envs import ENV_CONFIGS
from usvnav.evaluation.plots import plot_trajectories
from usvnav.experiments.runner import check_run_config, has_checkpoint, is_finished, train_or_resume
from usvnav.experiments.scenarios import SCENARIOS, scenario_config
from usvnav.io import atomic_write_bytes, writable
from usvnav.machine import measured_on
from usvnav.maps import load_map
from usvnav.planners.astar import grid_plan
from usvnav.planners.common import plan_json
from usvnav.planners.fmm import fmm_plan
from usvnav.training import runs


@dataclass(frozen=True)
class Claim:
    scenario: str
    paper: str
    """What the paper reports for it (qualitatively)."""


FIGURES: dict[str, tuple[str, list[Claim]]] = {
    "Fig. 10: single USV": (
        "single",
        [
            Claim("fig10a", "reaches the goal collision-free (1 obstacle, 30 px/step)"),
            Claim("fig10b", "reaches the goal collision-free (3 obstacles, 30 px/step)"),
            Claim("fig10c", "reaches the goal collision-free (complex map, 30 px/step)"),
            Claim("fig10d", "reaches the goal collision-free (complex map, 50 px/step)"),
        ],
    ),
    "Fig. 12: formation, fixed shape": (
        "formation",
        [
            Claim("fig12a", "succeeds, triangle kept"),
            Claim("fig12b", "succeeds, triangle kept"),
            Claim("fig12c", "succeeds, triangle kept"),
            Claim("fig12d", "fails: the fixed shape collides on the dense map"),
        ],
    ),
    "Fig. 14: formation, flexible shape": (
        "formation",
        [
            Claim("fig14a", "succeeds, shorter path and larger clearance than the fixed shape"),
            Claim("fig14b", "succeeds, shorter path and larger clearance than the fixed shape"),
            Claim("fig14c", "succeeds, shorter path and larger clearance than the fixed shape"),
            Claim("fig14d", "succeeds where the fixed shape collided (splits around the obstacle, re-forms)"),
        ],
    ),
}
FIGURES["Figs. 16, 17: real harbours (formations from exploring starts)"] = (
    "formation",
    [
        Claim("fig16", "the flexible formation passes the narrow Portsmouth entrance, shrinking and re-expanding"),
        Claim("fig17a", "Plymouth, fixed shape: succeeds"),
        Claim("fig17b", "Plymouth, flexible shape: succeeds with a shorter path and larger clearance than fixed"),
    ],
)

QUICK_EPISODES = {"single": 40_000, "formation": 200_000}
FULL_EPISODES = {"single": 40_000, "fixed": 100_000, "flexible": 600_000}
"""--quick uses the usvnav default budgets (40,000 and 200,000 episodes); --full the paper's (Tables 1, 2, 4)."""


def _budget(kind: str, mode: str | None, full: bool) -> int:
    if not full:
        return QUICK_EPISODES[kind]
    return FULL_EPISODES["single" if kind == "single" else (mode or "flexible")]


def run_scenario(name: str, root: Path, full: bool, seed: int, log: Any) -> dict[str, Any]:
    """Train (or resume, or reuse) one scenario and return its eval JSON."""
    sc = SCENARIOS[name]
    run = root / "runs" / name
    cfg = scenario_config(name, seed=seed, episodes=_budget(sc.kind, sc.mode, full))
    what = f"scenario {name}"
    if is_finished(run) or has_checkpoint(run):  # kept only if it is a run of this report's settings
        check_run_config(cfg, run, what, "the report")
    if is_finished(run):
        log(f"{name}: done earlier, reused")
        return train_or_resume(cfg, run, what=what, asker="the report")
    if has_checkpoint(run):
        log(f"{name}: resuming from its checkpoint")
    else:
        log(f"{name}: training ({sc.description}, budget {cfg.episodes:,} episodes)")
    t0 = time.perf_counter()
    result = train_or_resume(cfg, run, progress=True, what=what, asker="the report")
    log(f"{name}: {'success' if result['success'] else 'no success'} after {time.perf_counter() - t0:.0f} s")
    return result


def copy_figure(src: Path, dst: Path) -> None:
    """``src`` (a figure a run wrote) to ``dst`` through the one writer: a full disk is one line naming ``dst``
    (:class:`usvnav.io.WriteError`), never a truncated file; a figure that cannot be read is one line naming
    it."""
    from usvnav.io import cause

    try:
        data = src.read_bytes()
    except OSError as exc:
        raise runs.RunError(f"cannot read {src}: {cause(exc)}") from None
    atomic_write_bytes(dst, data)


def baseline(map_name: str, speed: float, max_turn: float, root: Path) -> dict[str, dict[str, Any]]:
    grid = load_map(map_name)
    scenario = grid.scenario
    assert scenario is not None  # every named map has one
    out = {}
    for method, planner in (("fmm", fmm_plan), ("astar", grid_plan)):
        r = plan_json(grid, scenario, planner(grid, scenario), map_name, speed, max_turn)
        plot_trajectories(grid, r, root / "figures" / f"{method}-{map_name}.png", title=f"{map_name}: {method}")
        out[method] = r
    return out


def decision_latency_s(run: Path) -> float:
    """Seconds per greedy decision of a trained policy (one observation, one forward pass)."""
    cfg = runs.load_config(run)
    core = cfg.make_core(cfg.load_grid(), 1, evaluation=True)
    agent = runs.load_policy(run, cfg)
    obs = core.observe()
    for _ in range(50):
        agent.greedy(obs)
    n = 1000
    t0 = time.perf_counter()
    for _ in range(n):
        agent.greedy(obs)
    return (time.perf_counter() - t0) / n


def _fmt_run(r: dict[str, Any], summary: dict[str, Any], geodesic: float, latency_s: float) -> str:
    m = r["metrics"]
    outcome = "success" if r["success"] else ("collision" if r["collision"] else "no arrival")
    shape = ""
    if r.get("kind") == "formation":
        shape = f", in shape {m['fraction_steps_all_pairs_in_range']:.0%} of steps"
        reform = m.get("reform")
        if reform:
            outside = reform["fraction_in_shape_outside_narrows"]
            shape += (
                f" ({'-' if outside is None else f'{outside:.0%}'} outside the narrows), "
                f"{len(reform['deformations'])} deformations "
                f"({', '.join(e['cause'] for e in reform['deformations']) or 'none'}), "
                f"{'re-formed' if reform['re_formed'] else 'not re-formed'}, "
                f"{'arrives in shape' if reform['arrives_in_shape'] else 'arrives out of shape'}, "
                f"widest pair {reform['max_pair_distance_px']:.0f} px"
            )
    return (
        f"{outcome}, path {m['path_length_px']:.0f} px ({m['path_length_px'] / geodesic:.2f} x geodesic), "
        f"clearance {m['min_clearance_px']:.1f} px{shape}; trained {summary['episodes']:,} episodes, "
        f"{summary['wall_s']:.0f} s{'' if summary['solved'] else ' (budget used up)'}; "
        f"{latency_s * 1e6:.0f} us per decision, every turn within the limit by construction"
    )


MIN_CLEARANCE_PX = 3.0
"""Fig. 14(b)'s "larger safety margin": the flexible formation keeps at least this far from land on a paper map."""


def _fixed_of(name: str) -> str | None:
    """The fixed-shape scenario a flexible one is compared with (same map)."""
    if name == "fig17b":
        return "fig17a"
    return "fig12" + name[-1] if name.startswith("fig14") else None


def clauses(name: str, r: dict[str, Any], results: dict[str, dict[str, Any]]) -> list[tuple[str, bool]]:
    """Each clause of the paper's sentence for this scenario, and whether the greedy rollout ``r`` holds it
    (``results``: the scenarios evaluated so far, for the fixed shape on the same map)."""
    m = r["metrics"]
    solved = bool(m.get("solved", r["success"]))
    if name == "fig12d":
        return [("the fixed shape fails on the dense map", not solved)]
    if r.get("kind") != "formation" or (name[:5] != "fig14" and name not in ("fig16", "fig17b")):
        return [("arrives collision-free" + (" in shape" if r.get("kind") == "formation" else ""), solved)]
    reform = m.get("reform", {})
    out: list[tuple[str, bool]] = [
        ("arrives collision-free", bool(r["success"])),
        ("arrives in shape", bool(reform.get("arrives_in_shape"))),
        ("every deformation re-forms within 5 steps of its cause", bool(reform.get("re_formed"))),
        ("no pair ever further apart than 2 x D3 max", bool(reform.get("keeps_together"))),
    ]
    if name != "fig14d":
        outside = reform.get("fraction_in_shape_outside_narrows")
        out.append(("in shape on >= 80% of the steps outside the narrows", outside is None or outside >= 0.8))
    fixed = results.get(_fixed_of(name) or "") or {"success": False, "metrics": {}}
    fixed_ok = bool(fixed["success"])
    if name in ("fig14a", "fig14b"):  # shorter and safer
        shorter = fixed_ok and m["path_length_px"] <= fixed["metrics"]["path_length_px"] * (1 + 1e-9)
        safer = fixed_ok and m["min_clearance_px"] >= fixed["metrics"]["min_clearance_px"]
        out += [("path no longer than the fixed shape's", not fixed_ok or shorter)]
        out += [("clearance at least the fixed shape's", not fixed_ok or safer)]
    if name.startswith("fig14"):  # a paper map
        out += [(f"clearance at least {MIN_CLEARANCE_PX:g} px", m["min_clearance_px"] >= MIN_CLEARANCE_PX)]
    # a split: land between two vessels during a deformation, whatever its label (a gap between obstacles is often
    # also the narrows; eval.json files written before the flag existed have only the label)
    splits = [e.get("land_between", e["cause"] == "land between vessels") for e in reform.get("deformations", [])]
    if name in ("fig14c", "fig14d"):
        out.append(("splits around an obstacle (land between vessels)", any(splits)))
        if name == "fig14d":
            out.append(("the fixed shape collides on this map", not fixed_ok))
    if name == "fig16":
        nar = m.get("narrows", {})
        inside, ranges = nar.get("pair_min_max_inside_px") or {}, m.get("pair_range_px", {})
        shrinks = any(span is not None and span[0] < ranges[pair][0] for pair, span in inside.items() if pair in ranges)
        out.append(("shrinks in the narrows (a pair closer than its range there)", shrinks))
        out.append(("passes the narrows", nar.get("steps_inside", 0) > 0))
    if name == "fig17b":
        turns = m["heading_change_sum_deg"]
        straighter = fixed_ok and turns < fixed["metrics"]["heading_change_sum_deg"]
        out.append(("leader straighter than the fixed shape's (heading-change sum)", not fixed_ok or straighter))
    return out


def verdict(name: str, r: dict[str, Any], results: dict[str, dict[str, Any]]) -> str:
    """Does usvnav show what the paper reports for this scenario? "matches" only when every clause holds, else
    "falls short: " and the clauses that do not."""
    held = clauses(name, r, results)
    failed = [c for c, ok in held if not ok]
    if failed:
        return "falls short: " + "; ".join(failed)
    return "matches (" + "; ".join(c for c, _ in held) + ")"


def _scenarios() -> list[str]:
    return [c.scenario for _, (_, claims) in FIGURES.items() for c in claims]


def _seeds_row(c: Any, kind: str, out: Path, evals: list[dict[str, Any]], summaries: list[dict[str, Any]]) -> str:
    """The report's row of one claim over the seeds: what was measured, each clause's count, the verdict, the
    share of seeds on which all clauses hold (Wilson 95%), and the planners' baselines."""
    from usvnav.stats import wilson_interval

    seeds = len(evals)
    sc = SCENARIOS[c.scenario]
    base = baseline(sc.map, sc.speed, ENV_CONFIGS[kind].max_turn_deg, out)
    geodesic = base["fmm"]["metrics"]["geodesic_px"]
    held = [dict(clauses(c.scenario, evals[s][c.scenario], evals[s])) for s in range(seeds)]
    names_of = list(held[0])
    counts = {k: sum(h[k] for h in held) for k in names_of}
    every = sum(all(h.values()) for h in held)
    low, high = wilson_interval(every, seeds)
    failed = [f"{k} ({counts[k]}/{seeds})" for k in names_of if counts[k] < seeds]
    said = "falls short: " + "; ".join(failed) if failed else "matches on every seed"
    rs = [evals[s][c.scenario] for s in range(seeds)]
    arrived = sum(bool(r["success"]) for r in rs)
    path = np.median([r["metrics"]["path_length_px"] for r in rs])
    clear = np.median([r["metrics"]["min_clearance_px"] for r in rs])
    wall = np.median([summaries[s][c.scenario]["wall_s"] for s in range(seeds)])
    measured = (
        f"arrived collision-free on {arrived}/{seeds}; median path {path:.0f} px ({path / geodesic:.2f} x "
        f"geodesic), median clearance {clear:.1f} px; median training {wall:.0f} s"
    )
    cells = [
        f"{'success' if base[m]['success'] else 'fail'}, {base[m]['metrics']['path_length_px']:.0f} px"
        for m in ("fmm", "astar")
    ]
    return (
        f"| {sc.figure} | {sc.map} | {c.paper} | {measured} | "
        + "; ".join(f"{k}: {counts[k]}/{seeds}" for k in names_of)
        + f" | {said} | {every}/{seeds} ({low:.0%}-{high:.0%}) | {cells[0]} | {cells[1]} | "
        f"[png](figures/{c.scenario}.png) |"
    )


def reproduce_over_seeds(
    out: Path, seeds: int, full: bool = False, address: str | None = None, log: Any = print
) -> Path:
    """Every scenario on seeds ``0 .. seeds - 1``, trained as a sweep on Ray (``out/sweep``), and
    ``out/REPORT.md`` with each clause counted over the seeds. A verdict says "matches" only when every clause
    holds on every seed; otherwise "falls short:" and each failing clause with the seeds it held on. Beside it,
    the share of seeds on which all clauses hold, with its Wilson 95% interval."""
    from usvnav.experiments.sweep import SweepConfig, sweep

    writable(out / "REPORT.md", "the report")  # before anything trains
    names = _scenarios()
    budgets = tuple((n, _budget(SCENARIOS[n].kind, SCENARIOS[n].mode, full)) for n in names)
    config = SweepConfig(tuple(names), tuple(range(seeds)), budgets=budgets)
    t0 = time.perf_counter()
    words = ["usvnav", "reproduce", "--full" if full else "--quick", "--out", str(out), "--seeds", str(seeds)]
    resume = shlex.join(words + (["--address", address] if address else []))
    sweep(config, out / "sweep", address, progress=True, log=log, resume=resume)
    trial = {(t.scenario, t.seed): out / "sweep" / "trials" / t.path for t in config.trials()}
    evals = [{n: json.loads((trial[n, s] / runs.EVAL).read_text()) for n in names} for s in range(seeds)]
    summaries = [{n: json.loads((trial[n, s] / runs.SUMMARY).read_text()) for n in names} for s in range(seeds)]
    lines = [
        f"# usvnav reproduction report ({'full' if full else 'quick'}, seeds 0-{seeds - 1})",
        "",
        f"Generated by `usvnav reproduce {'--full' if full else '--quick'} --seeds {seeds} --out {out}`: every "
        f"scenario trained from scratch on each of {seeds} seeds (a sweep on Ray: `sweep/`, each trial a run "
        "directory), judged by the greedy rollout from the scenario start. Each clause of the paper's sentence "
        "(`usvnav.experiments.reproduce.clauses`) is counted over the seeds, a flexible run compared with the fixed "
        'shape of its own seed. A verdict says "matches" only when every clause holds on every seed, else '
        '"falls short:" and the clauses that failed somewhere, with the seeds they held on; "all clauses" gives '
        "the seeds on which every clause held and its Wilson 95% interval. The planners are deterministic: one "
        "run each. Figures: seed 0.",
        "",
        measured_on(),
        "",
    ]
    for title, (kind, claims) in FIGURES.items():
        lines += [
            f"## {title}",
            "",
            "| scenario | map | paper reports | usvnav over seeds | clauses (seeds that hold them) | verdict | "
            "all clauses | fast marching | grid path | figure |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for c in claims:
            copy_figure(trial[c.scenario, 0] / "trajectory.png", out / "figures" / f"{c.scenario}.png")
            lines.append(_seeds_row(c, kind, out, evals, summaries))
        lines.append("")
    trained = sum(s["wall_s"] for per_seed in summaries for s in per_seed.values())
    return _write_report(out, lines, len(names) * seeds, trained, t0)


def reproduce(out: Path, full: bool = False, seed: int = 0, log: Any = print) -> Path:
    """Run everything and write ``out/REPORT.md``; returns its path."""
    writable(out / "REPORT.md", "the report")  # before anything trains (the writer makes the folders)
    t0 = time.perf_counter()
    lines = [
        f"# usvnav reproduction report ({'full' if full else 'quick'})",
        "",
        "Generated by `usvnav reproduce " + ("--full" if full else "--quick") + f" --out {out}` (seed {seed}). "
        "Each row: what the paper reports, what usvnav measured (greedy rollout from the scenario start after "
        "training from scratch), and the classical planners on the same map (fast marching with land inflated "
        "by 2 px; the 8-connected grid shortest path). Geodesic = the fast-marching distance from the start to "
        "the goal area. Formation scenarios run at 30 px/step (usvnav's documentation, The formation). A verdict "
        'says "matches" only when every clause of the paper\'s sentence for that figure holds (listed), else '
        '"falls short:" and the clauses that do not (`usvnav.experiments.reproduce.clauses`).',
        "",
        measured_on(),
        "",
    ]
    results: dict[str, dict[str, Any]] = {}
    for title, (kind, claims) in FIGURES.items():
        lines += [
            f"## {title}",
            "",
            "| scenario | map | paper reports | usvnav | verdict | fast marching | grid path | figure |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for c in claims:
            sc = SCENARIOS[c.scenario]
            r = run_scenario(c.scenario, out, full, seed, log)
            summary = json.loads((out / "runs" / c.scenario / "summary.json").read_text())
            base = baseline(sc.map, sc.speed, ENV_CONFIGS[kind].max_turn_deg, out)
            geodesic = base["fmm"]["metrics"]["geodesic_px"]
            fig = out / "figures" / f"{c.scenario}.png"
            copy_figure(out / "runs" / c.scenario / "trajectory.png", fig)
            links = f"[png](figures/{fig.name})"
            pairs = out / "runs" / c.scenario / "pair_distances.png"
            if pairs.is_file():  # a formation's pair distances over time, ranges and narrows shaded
                copy_figure(pairs, out / "figures" / f"{c.scenario}-pairs.png")
                links += f", [pairs](figures/{c.scenario}-pairs.png)"
            cells = []
            for method in ("fmm", "astar"):
                m = base[method]["metrics"]
                cells.append(
                    f"{'success' if base[method]['success'] else 'fail'}, {m['path_length_px']:.0f} px "
                    f"({m['ratio_to_geodesic']:.3f} x), clearance {m['min_clearance_px']:.1f} px, "
                    f"{m['infeasible_turns']} turns over the limit, {m['planning_s'] * 1000:.0f} ms"
                )
            results[c.scenario] = r
            measured = _fmt_run(r, summary, geodesic, decision_latency_s(out / "runs" / c.scenario))
            lines.append(
                f"| {sc.figure} | {sc.map} | {c.paper} | {measured} | "
                f"{verdict(c.scenario, r, results)} | {cells[0]} | {cells[1]} | {links} |"
            )
        lines.append("")
    trained = sum(json.loads((out / "runs" / n / "summary.json").read_text())["wall_s"] for n in results)
    return _write_report(out, lines, len(results), trained, t0)


def _write_report(out: Path, lines: list[str], n_runs: int, trained_s: float, t0: float) -> Path:
    lines.append(
        f"Training wall time summed over the {n_runs} runs: {trained_s:.0f} s; this invocation "
        f"(reusing finished runs): {time.perf_counter() - t0:.0f} s."
    )
    report = out / "REPORT.md"
    atomic_write_bytes(report, ("\n".join(lines) + "\n").encode())
    return report
