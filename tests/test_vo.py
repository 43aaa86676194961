"""The velocity-obstacle baseline on the Imazu situations, judged by usvnav.traffic.judge."""

from __future__ import annotations

import numpy as np
import pytest

from usvnav.planners.vo import vo_route
from usvnav.traffic import Encounter, imazu_situation, judge


def _sail(number, speed=5.0, tcpa=600.0):
    s = imazu_situation(number, own_speed=speed, tcpa_s=tcpa)
    goal = (s.meet[0], 2 * s.meet[1] - s.own_start[1])  # as far past the meeting point as the start is before it
    t, xy = vo_route(s.own_start, 0.0, speed, goal, s.targets)
    reports = judge(t, xy, s.targets, initial_course_deg=0.0)
    straight = np.hypot(goal[0] - s.own_start[0], goal[1] - s.own_start[1]) / speed
    arrived = np.hypot(*(xy[-1] - np.array(goal))) <= 50.0
    return reports, t[-1] / straight - 1.0, arrived


@pytest.mark.parametrize(("number", "role"), [(1, Encounter.HEAD_ON), (2, Encounter.CROSSING_GIVE_WAY),
                                               (3, Encounter.OVERTAKING)])  # fmt: skip
def test_the_one_target_situations_are_resolved_by_the_rules(number, role):
    (report,), lost, arrived = _sail(number)
    assert arrived and lost < 0.05
    assert report.encounter is role and not report.intruded and report.complies is True, report.why


@pytest.mark.parametrize(("speed", "tcpa"), [(5.0, 600.0), (2.0, 1200.0), (8.0, 400.0)])
def test_over_the_22_situations_the_baseline_keeps_its_measured_figures(speed, tcpa):
    """What this first baseline does (docs: the traffic page), at three speeds: every situation arrives without a
    domain intrusion; at 5 and 8 m/s at least 15 of 22 comply with every rule (the failures are multi-target
    conflicts between a stand-on duty and a give-way one), at 2 m/s at least 9."""
    results = {n: _sail(n, speed, tcpa) for n in range(1, 23)}
    intruded = [n for n, (reps, _, _) in results.items() if any(r.intruded for r in reps)]
    arrived = [n for n, (_, _, ok) in results.items() if ok]
    complies = [n for n, (reps, _, _) in results.items() if all(r.complies is not False for r in reps)]
    assert not intruded and len(arrived) == 22, (intruded, arrived)
    assert len(complies) >= (9 if speed < 3 else 15), complies
    assert np.median([lost for _, lost, _ in results.values()]) < 0.05
