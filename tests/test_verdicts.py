"""The reproduce report's verdicts check every clause of the paper's sentence, and say which one fails."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from usvnav.experiments.reproduce import clauses, verdict


def result(**metrics: Any) -> dict[str, Any]:
    """An eval JSON of a flexible formation that holds every clause, with ``metrics`` overridden."""
    m: dict[str, Any] = {
        "solved": True,
        "path_length_px": 600.0,
        "min_clearance_px": 5.0,
        "heading_change_sum_deg": 100.0,
        "reform": {
            "arrives_in_shape": True,
            "re_formed": True,
            "keeps_together": True,
            "fraction_in_shape_outside_narrows": 0.9,
            "deformations": [{"start": 3, "end": 5, "cause": "land between vessels", "steps_to_reform": 2}],
        },
        "pair_range_px": {"leader-follower_1": [20.0, 45.0], "follower_1-follower_2": [30.0, 65.0]},
        "narrows": {
            "steps_inside": 4,
            "pair_min_max_inside_px": {"follower_1-follower_2": [12.0, 40.0]},
            "pair_min_max_outside_px": {"follower_1-follower_2": [35.0, 50.0]},
        },
    }
    for key, value in metrics.items():
        if key in ("reform", "narrows"):
            m[key].update(value)
        else:
            m[key] = value
    return {"kind": "formation", "success": True, "collision": False, "metrics": m}


FIXED = {"kind": "formation", "success": True, "metrics": {"path_length_px": 660.0, "min_clearance_px": 4.0,
                                                           "heading_change_sum_deg": 140.0}}  # fmt: skip
RESULTS = {"fig12a": FIXED, "fig12b": FIXED, "fig12c": FIXED, "fig12d": {**FIXED, "success": False}, "fig17a": FIXED}


@pytest.mark.parametrize("name", ["fig14a", "fig14b", "fig14c", "fig14d", "fig16", "fig17b"])
def test_all_clauses_hold_matches(name):
    said = verdict(name, result(), RESULTS)
    assert said.startswith("matches (") and "arrives in shape" in said


@pytest.mark.parametrize(
    ("name", "change", "clause"),
    [
        ("fig14a", {"path_length_px": 700.0}, "path no longer than the fixed shape's"),
        ("fig14a", {"min_clearance_px": 3.5}, "clearance at least the fixed shape's"),
        ("fig14c", {"min_clearance_px": 2.0}, "clearance at least 3 px"),
        ("fig14a", {"reform": {"arrives_in_shape": False}}, "arrives in shape"),
        ("fig14b", {"reform": {"re_formed": False}}, "every deformation re-forms"),
        ("fig16", {"reform": {"keeps_together": False}}, "no pair ever further apart"),
        ("fig17b", {"reform": {"fraction_in_shape_outside_narrows": 0.7}}, "on >= 80% of the steps"),
        ("fig14c", {"reform": {"deformations": []}}, "splits around an obstacle"),
        (
            "fig14d",
            {
                "reform": {
                    "deformations": [
                        {"start": 3, "end": 5, "cause": "narrows", "land_between": False, "steps_to_reform": 2}
                    ]
                }
            },
            "splits around an obstacle",
        ),  # fmt: skip
        ("fig14d", {"min_clearance_px": 1.0}, "clearance at least 3 px"),
        ("fig16", {"narrows": {"pair_min_max_inside_px": {"follower_1-follower_2": [31.0, 50.0]}}}, "shrinks"),
        ("fig16", {"narrows": {"steps_inside": 0}}, "passes the narrows"),
        ("fig17b", {"heading_change_sum_deg": 150.0}, "leader straighter than the fixed shape's"),
    ],
)
def test_each_failing_clause_is_named(name, change, clause):
    said = verdict(name, result(**copy.deepcopy(change)), RESULTS)
    assert said.startswith("falls short: ") and clause in said
    assert said.count(";") == 0  # only that clause fails


def test_a_split_in_the_narrows_counts_as_a_split():
    narrows_split = {"start": 3, "end": 5, "cause": "narrows", "land_between": True, "steps_to_reform": 2}
    for name in ("fig14c", "fig14d"):
        held = dict(clauses(name, result(reform={"deformations": [narrows_split]}), RESULTS))
        assert held["splits around an obstacle (land between vessels)"], name


def test_no_arrival_fails_the_arrival_clause_and_fixed_dense_must_fail():
    r = result()
    r["success"] = False
    assert "arrives collision-free" in verdict("fig14a", r, RESULTS)
    assert verdict("fig14d", result(), {**RESULTS, "fig12d": FIXED}).startswith("falls short: the fixed shape")
    assert verdict("fig12d", {"success": False, "metrics": {"solved": False}}, {}).startswith("matches")
    assert verdict("fig12d", {"success": True, "metrics": {"solved": True}}, {}).startswith("falls short")


def test_fig14d_reports_but_does_not_require_the_in_shape_fraction():
    held = dict(clauses("fig14d", result(reform={"fraction_in_shape_outside_narrows": 0.3}), RESULTS))
    assert all(held.values()) and not any("80%" in c for c in held)
