"""Other vessels on the water: targets that move (constant velocity or a track), the closest point of approach,
the COLREG encounter of each target (rules 13-17), and the 22 encounter situations of Imazu (1987).

Frames as everywhere in usvnav (SPEC section 1): x east, y north, headings counter-clockwise from +x in radians
inside; courses that cross an interface are true (degrees clockwise from north, SPEC section 9). The functions
here take any consistent length unit (px or metres) and seconds.
"""

from usvnav.traffic.encounters import Encounter, classify, closest_approach, relative_bearing_deg
from usvnav.traffic.imazu import IMAZU, ImazuSituation, imazu_situation
from usvnav.traffic.judge import EncounterReport, Rules, judge
from usvnav.traffic.targets import Targets, course_to_heading, heading_to_course

DEFAULT_DOMAIN_M = Rules().domain_radius
"""The ship domain of a plan with traffic when none is given: a circle of 50 m round the own vessel (about four
lengths of a 12 m harbour USV; :class:`usvnav.traffic.judge.Rules`)."""

__all__ = [
    "DEFAULT_DOMAIN_M",
    "IMAZU",
    "Encounter",
    "EncounterReport",
    "ImazuSituation",
    "Rules",
    "Targets",
    "classify",
    "closest_approach",
    "course_to_heading",
    "heading_to_course",
    "imazu_situation",
    "judge",
    "relative_bearing_deg",
]
