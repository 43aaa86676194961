"""``usvnav reproduce`` on a small subset with tiny budgets: the report, its figures, and resuming."""

from __future__ import annotations

import pytest

import usvnav.experiments.reproduce as rep


def _small_report(monkeypatch):
    """Two scenarios on tiny budgets."""
    monkeypatch.setattr(rep, "QUICK_EPISODES", {"single": 300, "formation": 200})
    monkeypatch.setattr(
        rep,
        "FIGURES",
        {
            "Fig. 10: single USV": ("single", [rep.Claim("fig10d", "reaches the goal")]),
            "Fig. 12: formation, fixed shape": ("formation", [rep.Claim("fig12d", "fails")]),
        },
    )


@pytest.mark.slow
def test_reproduce_subset_writes_report_and_resumes(tmp_path, monkeypatch):
    _small_report(monkeypatch)
    logs: list[str] = []
    report = rep.reproduce(tmp_path, log=logs.append)
    text = report.read_text()
    assert "| Fig. 10(d) | complex | reaches the goal |" in text
    assert "| Fig. 12(d) | dense | fails |" in text
    for f in ("fig10d.png", "fig12d.png", "fmm-complex.png", "astar-dense.png"):
        assert (tmp_path / "figures" / f).is_file()
    assert (tmp_path / "runs" / "fig12d" / "actions.csv").is_file()
    logs.clear()
    rep.reproduce(tmp_path, log=logs.append)  # finished scenarios are not redone
    assert all("reused" in m for m in logs)


@pytest.mark.slow
def test_reproduce_over_seeds_counts_every_clause_on_every_seed(tmp_path, monkeypatch):
    """Two seeds through the sweep (a local Ray): each clause is judged per seed, the fixed shape of the dense map
    "fails" on both; the report's counts are the per-seed clauses of the trials' own eval JSON."""
    pytest.importorskip("ray")
    import json

    _small_report(monkeypatch)
    text = rep.reproduce_over_seeds(tmp_path, 2, log=lambda m: None).read_text()
    import ray

    ray.shutdown()
    trials = tmp_path / "sweep" / "trials"
    for name in ("fig10d", "fig12d"):
        evals = [json.loads((trials / name / "default" / f"seed{s}" / "eval.json").read_text()) for s in (0, 1)]
        held = [dict(rep.clauses(name, e, {name: e})) for e in evals]
        (clause,) = held[0]
        count = sum(h[clause] for h in held)
        assert f"{clause}: {count}/2 |" in text
        row = next(line for line in text.splitlines() if line.startswith(f"| {rep.SCENARIOS[name].figure} |"))
        assert ("matches on every seed" in row) == (count == 2)
        assert f"| {count}/2 (" in row
        assert json.loads((trials / name / "default" / "seed1" / "config.json").read_text())["seed"] == 1
    assert "seeds 0-1" in text and (tmp_path / "figures" / "fig12d.png").is_file()
