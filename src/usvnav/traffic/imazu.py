"""The 22 encounter situations of Imazu (1987), the standard test of collision avoidance with one to three target
ships (Sawada et al. 2021, JMST; TUD_RL's ``Imazu`` environments).

In every situation the own ship sails north and each target on its own course, all placed so that, keeping
course and speed, every one of them reaches the same point at the same time ``tcpa_s``: without a manoeuvre,
every target's CPA is 0 at that time. The targets' true courses below (degrees clockwise from north) follow
TUD_RL's formalisation; a target marked slow is overtaken (same course as the own ship at ``SLOW`` of its
speed). In that formalisation situations 5 and 8, and 15 and 22, have the same courses: they are kept as given
(22 situations, numbered as everywhere), and a benchmark over them counts those pairs twice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usvnav.traffic.targets import Targets

SLOW = 0.5
"""Speed of an overtaken target as a fraction of the own ship's (the sources slow it; their figures differ)."""

IMAZU: dict[int, tuple[tuple[float, bool], ...]] = {
    1: ((180.0, False),),
    2: ((270.0, False),),
    3: ((0.0, True),),
    4: ((45.0, False),),
    5: ((180.0, False), (270.0, False)),
    6: ((350.0, False), (315.0, False)),
    7: ((0.0, True), (315.0, False)),
    8: ((180.0, False), (270.0, False)),
    9: ((330.0, False), (270.0, False)),
    10: ((270.0, False), (15.0, False)),
    11: ((90.0, False), (330.0, False)),
    12: ((315.0, False), (350.0, False)),
    13: ((180.0, False), (10.0, False), (45.0, False)),
    14: ((350.0, False), (315.0, False), (270.0, False)),
    15: ((0.0, True), (315.0, False), (270.0, False)),
    16: ((45.0, False), (90.0, False), (270.0, False)),
    17: ((0.0, True), (10.0, False), (315.0, False)),
    18: ((225.0, False), (345.0, False), (330.0, False)),
    19: ((15.0, False), (345.0, False), (225.0, False)),
    20: ((0.0, True), (345.0, False), (270.0, False)),
    21: ((345.0, False), (15.0, False), (270.0, False)),
    22: ((0.0, True), (315.0, False), (270.0, False)),
}
"""Per situation, each target's true course (deg) and whether it is the slow, overtaken one."""


@dataclass(frozen=True)
class ImazuSituation:
    """One situation laid out: the own ship's start ``(x, y)`` and course (north), its speed, the meeting point
    and time, and the targets (constant velocity from t = 0)."""

    number: int
    own_start: tuple[float, float]
    own_course_deg: float
    own_speed: float
    meet: tuple[float, float]
    tcpa_s: float
    targets: Targets


def imazu_situation(
    number: int, own_speed: float, tcpa_s: float, meet: tuple[float, float] = (0.0, 0.0)
) -> ImazuSituation:
    """Situation ``number`` (1-22) for an own ship of ``own_speed`` (length unit per s) meeting every target at
    ``meet`` after ``tcpa_s`` seconds."""
    if number not in IMAZU:
        raise ValueError(f"Imazu situation {number} does not exist: they are numbered 1 to 22")
    if not (own_speed > 0 and tcpa_s > 0):
        raise ValueError(f"the own speed and the time to the meeting must be positive, got {own_speed}, {tcpa_s}")
    mx, my = meet
    rows = []
    for k, (course, slow) in enumerate(IMAZU[number], start=1):
        speed = own_speed * (SLOW if slow else 1.0)
        c = np.radians(course)
        x0, y0 = mx - speed * np.sin(c) * tcpa_s, my - speed * np.cos(c) * tcpa_s
        rows.append((f"T{k}", 0.0, float(x0), float(y0), course, speed))
    own = (mx, my - own_speed * tcpa_s)
    return ImazuSituation(number, own, 0.0, own_speed, (mx, my), tcpa_s, Targets.from_rows(rows))
