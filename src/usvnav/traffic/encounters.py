"""The closest point of approach of two vessels and the COLREG encounter one is in with the other.

The encounter follows the rules' own geometry (COLREG 1972, rules 13-17), in the sector form of Tam & Bucknall
(2010):

* **overtaking** (rule 13): the own vessel comes up on the target from more than 22.5 deg abaft its beam, i.e.
  the own vessel's bearing from the target, relative to the target's heading, lies in [112.5, 247.5] deg; the
  overtaking vessel keeps out of the way;
* **being overtaken**: the same with the roles exchanged (the target in the own stern sector); the own vessel
  stands on (rule 17);
* **head-on** (rule 14): the target within ``head_on_deg`` of dead ahead and on a course within ``head_on_deg``
  of the reciprocal of the own one; both alter to starboard;
* **crossing** (rule 15) otherwise: the vessel that has the other on her own starboard side keeps out of the way
  (give-way, rule 16), the other stands on (rule 17).

Overtaking is decided first: rule 13 applies "notwithstanding anything contained in the rules of Part B".
"""

from __future__ import annotations

import enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

ABAFT_BEAM_DEG = 112.5
"""The stern sector's edge: 22.5 deg abaft the beam (COLREG rule 13 (b), the sternlight's arc, rule 21 (d))."""
HEAD_ON_DEG = 6.0
"""Default half-width of "ahead or nearly ahead" and "reciprocal or nearly reciprocal" (rule 14), as the masthead
lights' of the other vessel seen in line or nearly (about a point's half; Tam & Bucknall use 6 deg)."""


class Encounter(enum.Enum):
    """The own vessel's role against one target, and the rule that gives it."""

    HEAD_ON = "head-on"
    CROSSING_GIVE_WAY = "crossing give-way"
    CROSSING_STAND_ON = "crossing stand-on"
    OVERTAKING = "overtaking"
    OVERTAKEN = "being overtaken"

    @property
    def rule(self) -> int:
        """The COLREG rule that says what the own vessel must do."""
        return {"head-on": 14, "crossing give-way": 16, "crossing stand-on": 17, "overtaking": 13,
                "being overtaken": 17}[self.value]  # fmt: skip

    @property
    def gives_way(self) -> bool:
        """Whether the own vessel must keep out of the way (head-on: both must alter)."""
        return self in (Encounter.HEAD_ON, Encounter.CROSSING_GIVE_WAY, Encounter.OVERTAKING)


def closest_approach(
    p_own: ArrayLike, v_own: ArrayLike, p_target: ArrayLike, v_target: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """``(dcpa, tcpa)`` of vessels at positions ``p`` (..., 2) with constant velocities ``v`` (..., 2): the least
    distance between them from now on and when it comes (``tcpa`` 0 when they are opening or keep their
    distance, or close at under a millionth of their speeds; a CPA already past counts as now)."""
    r = np.asarray(p_target, np.float64) - np.asarray(p_own, np.float64)
    w = np.asarray(v_target, np.float64) - np.asarray(v_own, np.float64)
    ww = np.einsum("...i,...i->...", w, w)
    speeds = np.einsum("...i,...i->...", np.asarray(v_own, np.float64), np.asarray(v_own, np.float64))
    speeds = speeds + np.einsum("...i,...i->...", np.asarray(v_target, np.float64), np.asarray(v_target, np.float64))
    closing = ww > 1e-12 * speeds  # a relative speed under a millionth of theirs keeps the distance
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(closing, -np.einsum("...i,...i->...", r, w) / ww, 0.0)
    t = np.maximum(t, 0.0)
    d = np.linalg.norm(r + w * t[..., None], axis=-1)
    return d, t


def relative_bearing_deg(p_from: ArrayLike, course_deg: ArrayLike, p_to: ArrayLike) -> FloatArray:
    """The bearing of ``p_to`` from a vessel at ``p_from`` on true course ``course_deg``, relative to its heading:
    degrees clockwise from dead ahead, in [0, 360)."""
    d = np.asarray(p_to, np.float64) - np.asarray(p_from, np.float64)
    true = np.degrees(np.arctan2(d[..., 0], d[..., 1]))  # clockwise from north: atan2(east, north)
    return np.mod(true - np.asarray(course_deg, np.float64), 360.0)


def _astern(bearing: FloatArray) -> NDArray[np.bool_]:
    return (bearing >= ABAFT_BEAM_DEG) & (bearing <= 360.0 - ABAFT_BEAM_DEG)


def _within(angle: FloatArray, centre: float, half: float) -> NDArray[np.bool_]:
    return np.abs(np.mod(angle - centre + 180.0, 360.0) - 180.0) <= half


def classify(
    p_own: ArrayLike, course_own: ArrayLike, p_target: ArrayLike, course_target: ArrayLike,
    head_on_deg: float = HEAD_ON_DEG,
) -> Encounter | NDArray[np.object_]:  # fmt: skip
    """The own vessel's :class:`Encounter` with the target (positions (..., 2), true courses in degrees); an
    array of them for arrays of vessels."""
    target_from_own = relative_bearing_deg(p_own, course_own, p_target)
    own_from_target = relative_bearing_deg(p_target, course_target, p_own)
    reciprocal = _within(np.asarray(course_target, np.float64) - np.asarray(course_own, np.float64), 180.0, head_on_deg)
    head_on = _within(target_from_own, 0.0, head_on_deg) & reciprocal
    starboard = target_from_own < 180.0
    out = np.where(
        _astern(own_from_target), Encounter.OVERTAKING,
        np.where(_astern(target_from_own), Encounter.OVERTAKEN,
                 np.where(head_on, Encounter.HEAD_ON,
                          np.where(starboard, Encounter.CROSSING_GIVE_WAY, Encounter.CROSSING_STAND_ON))),
    )  # fmt: skip
    return out.item() if out.ndim == 0 else out
