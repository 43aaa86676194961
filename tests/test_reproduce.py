"""``usvnav reproduce`` on a small subset with tiny budgets: the report, its figures, and resuming."""

from __future__ import annotations

import pytest

import usvnav.experiments.reproduce as rep


@pytest.mark.slow
def test_reproduce_subset_writes_report_and_resumes(tmp_path, monkeypatch):
    monkeypatch.setattr(rep, "QUICK_EPISODES", {"single": 300, "formation": 200})
    monkeypatch.setattr(
        rep,
        "FIGURES",
        {
            "Fig. 10: single USV": ("single", [rep.Claim("fig10d", "reaches the goal")]),
            "Fig. 12: formation, fixed shape": ("formation", [rep.Claim("fig12d", "fails")]),
        },
    )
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
