"""The velocity-obstacle baseline on the Imazu situations, judged by usvnav.traffic.judge."""

from __future__ import annotations

import numpy as np
import pytest

from usvnav.planners.vo import vo_route
from usvnav.traffic import Encounter, imazu_situation, judge


def _sail(number):
    s = imazu_situation(number, own_speed=5.0, tcpa_s=600.0)
    goal = (s.meet[0], 2 * s.meet[1] - s.own_start[1])  # as far past the meeting point as the start is before it
    t, xy = vo_route(s.own_start, 0.0, 5.0, goal, s.targets)
    reports = judge(t, xy, s.targets, initial_course_deg=0.0)
    straight = np.hypot(goal[0] - s.own_start[0], goal[1] - s.own_start[1]) / 5.0
    arrived = np.hypot(*(xy[-1] - np.array(goal))) <= 50.0
    return reports, t[-1] / straight - 1.0, arrived


@pytest.mark.parametrize(("number", "role"), [(1, Encounter.HEAD_ON), (2, Encounter.CROSSING_GIVE_WAY),
                                               (3, Encounter.OVERTAKING)])  # fmt: skip
def test_the_one_target_situations_are_resolved_by_the_rules(number, role):
    (report,), lost, arrived = _sail(number)
    assert arrived and lost < 0.05
    assert report.encounter is role and not report.intruded and report.complies is True, report.why


def test_over_the_22_situations_the_baseline_keeps_its_measured_figures():
    """What this first baseline does (docs: the traffic page): 21 of 22 without a domain intrusion, 19 arrive,
    15 comply with every rule; its failures are multi-target conflicts between a stand-on duty and a give-way one,
    and three situations it does not finish (4, 13, 16)."""
    results = {n: _sail(n) for n in range(1, 23)}
    intruded = [n for n, (reps, _, _) in results.items() if any(r.intruded for r in reps)]
    arrived = [n for n, (_, _, ok) in results.items() if ok]
    complies = [n for n, (reps, _, _) in results.items() if all(r.complies is not False for r in reps)]
    assert len(intruded) <= 1 and len(arrived) >= 19 and len(complies) >= 15, (intruded, arrived, complies)
    lost = [lost for _, lost, ok in results.values() if ok]
    assert np.median(lost) < 0.05
