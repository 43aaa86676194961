"""Other vessels: targets' positions in time, the closest point of approach, the COLREG encounter of each rule on
its textbook geometry and at its boundaries, and the Imazu situations laid out."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvnav.traffic import (
    IMAZU,
    Encounter,
    Targets,
    classify,
    closest_approach,
    course_to_heading,
    heading_to_course,
    imazu_situation,
    relative_bearing_deg,
)
from usvnav.traffic.targets import read_traffic_csv, velocity


def test_courses_and_headings_convert_both_ways():
    assert course_to_heading(0.0) == pytest.approx(np.pi / 2)  # north is +y
    assert course_to_heading(90.0) == pytest.approx(0.0)  # east is +x
    assert heading_to_course(np.pi) == pytest.approx(270.0)  # west
    np.testing.assert_allclose(velocity(90.0, 2.0), [2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(velocity(180.0, 3.0), [0.0, -3.0], atol=1e-12)


# ---------------------------------------------------------------- closest point of approach, by hand
def test_cpa_of_two_vessels_meeting_head_on():
    # 1,000 m apart on reciprocal courses at 5 m/s each: they meet after 100 s
    d, t = closest_approach([0, 0], [0, 5], [0, 1000], [0, -5])
    assert d == pytest.approx(0.0) and t == pytest.approx(100.0)


def test_cpa_of_a_crossing_with_an_offset():
    # own north at 4 m/s from the origin; target west at 3 m/s from (800, 300): relative position (800, 300),
    # relative velocity (-3, -4); t = -(r.w)/|w|^2 = (2400 + 1200) / 25 = 144 s; r + w t = (368, -276): 460 m
    d, t = closest_approach([0, 0], [0, 4], [800, 300], [-3, 0])
    assert t == pytest.approx(144.0) and d == pytest.approx(460.0)


def test_cpa_of_vessels_that_keep_or_open_their_distance_is_now():
    d, t = closest_approach([0, 0], [1, 1], [30, 40], [1, 1])  # the same velocity: the distance never changes
    assert t == 0.0 and d == pytest.approx(50.0)
    d, t = closest_approach([0, 0], [0, 5], [0, -100], [0, -5])  # opening: the CPA is behind them
    assert t == 0.0 and d == pytest.approx(100.0)


finite = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(finite, min_size=8, max_size=8))
def test_cpa_is_the_least_distance_over_time_brute_force(v):
    po, vo, pt, vt = np.array(v[0:2]), np.array(v[2:4]) / 50, np.array(v[4:6]), np.array(v[6:8]) / 50
    d, t = closest_approach(po, vo, pt, vt)
    times = np.linspace(0.0, 2.0e3, 200_001)
    gaps = np.linalg.norm((pt + vt * times[:, None]) - (po + vo * times[:, None]), axis=1)
    assert d <= gaps.min() + 1e-9  # never more than any sampled distance
    assert d == pytest.approx(np.linalg.norm((pt + vt * t) - (po + vo * t)), abs=1e-9)  # and it is reached at t
    if t < 2.0e3:
        step = times[1] - times[0]  # a sample lies within half a step of the CPA: the gap there is at most that
        assert gaps.min() - d <= step * np.linalg.norm(vt - vo) + 1e-9


def test_cpa_is_batched():
    p = np.zeros((3, 2))
    d, t = closest_approach(p, [[0, 5]] * 3, [[0, 1000], [800, 300], [0, -100]], [[0, -5], [-3, -4], [0, -5]])
    assert d.shape == t.shape == (3,) and t[2] == 0.0


# ---------------------------------------------------------------- the encounter, rule by rule
def test_relative_bearing_is_clockwise_from_the_bow():
    assert relative_bearing_deg([0, 0], 0.0, [0, 10]) == pytest.approx(0.0)  # dead ahead
    assert relative_bearing_deg([0, 0], 0.0, [10, 0]) == pytest.approx(90.0)  # starboard beam
    assert relative_bearing_deg([0, 0], 90.0, [0, 10]) == pytest.approx(270.0)  # heading east: north is to port


@pytest.mark.parametrize(
    ("target_xy", "target_course", "expected"),
    [
        ((0, 1000), 180.0, Encounter.HEAD_ON),  # rule 14: dead ahead, reciprocal
        ((50, 1000), 183.0, Encounter.HEAD_ON),  # nearly ahead (2.9 deg), nearly reciprocal (3 deg)
        ((1000, 1000), 270.0, Encounter.CROSSING_GIVE_WAY),  # rule 15: on the own starboard side
        ((-1000, 1000), 90.0, Encounter.CROSSING_STAND_ON),  # on the port side: rule 17
        ((0, 500), 0.0, Encounter.OVERTAKING),  # rule 13: coming up from astern of it
        ((0, -500), 0.0, Encounter.OVERTAKEN),  # it comes up from astern: stand on
        ((600, -500), 330.0, Encounter.OVERTAKEN),  # from the starboard quarter, converging
    ],
)
def test_textbook_geometries_of_each_rule(target_xy, target_course, expected):
    got = classify((0.0, 0.0), 0.0, target_xy, target_course)
    assert got is expected, got
    assert got.rule == {Encounter.HEAD_ON: 14, Encounter.CROSSING_GIVE_WAY: 16, Encounter.CROSSING_STAND_ON: 17,
                        Encounter.OVERTAKING: 13, Encounter.OVERTAKEN: 17}[expected]  # fmt: skip


def _seen_from_target_at(bearing_deg: float) -> Encounter:
    """The own ship (north) seen from a target sailing north 1 km away, at ``bearing_deg`` relative to its bow."""
    b = np.radians(bearing_deg)
    target = -1000 * np.array([np.sin(b), np.cos(b)])  # the target lies opposite the own ship's bearing from it
    return classify((0.0, 0.0), 0.0, target, 0.0)


def test_overtaking_starts_22_5_deg_abaft_the_beam():
    assert _seen_from_target_at(112.6) is Encounter.OVERTAKING and _seen_from_target_at(247.4) is Encounter.OVERTAKING
    assert _seen_from_target_at(112.4) is not Encounter.OVERTAKING
    assert _seen_from_target_at(247.6) is not Encounter.OVERTAKING


def test_head_on_holds_within_its_tolerance_only():
    ahead = (0.0, 1000.0)
    assert classify((0, 0), 0.0, ahead, 185.9) is Encounter.HEAD_ON
    assert classify((0, 0), 0.0, ahead, 186.1) is Encounter.CROSSING_GIVE_WAY  # not reciprocal enough: crossing
    off = (1000 * np.sin(np.radians(6.1)), 1000 * np.cos(np.radians(6.1)))  # 6.1 deg to starboard
    assert classify((0, 0), 0.0, off, 180.0) is Encounter.CROSSING_GIVE_WAY
    assert classify((0, 0), 0.0, off, 180.0, head_on_deg=10.0) is Encounter.HEAD_ON


def test_classification_is_batched():
    got = classify(np.zeros((2, 2)), [0.0, 0.0], [[0, 1000], [1000, 1000]], [180.0, 270.0])
    assert list(got) == [Encounter.HEAD_ON, Encounter.CROSSING_GIVE_WAY]


# ---------------------------------------------------------------- targets in time
def test_a_single_row_is_a_constant_velocity_from_its_time():
    tg = Targets.from_rows([("a", 10.0, 0.0, 0.0, 90.0, 2.0)])
    p = tg.positions([0.0, 10.0, 25.0])
    assert np.isnan(p[0, 0]).all()  # not on the water before its first row
    np.testing.assert_allclose(p[0, 1:], [[0.0, 0.0], [30.0, 0.0]], atol=1e-12)


def test_a_track_is_interpolated_then_continued_at_its_last_course():
    tg = Targets.from_rows([("b", 0.0, 0.0, 0.0, 0.0, 1.0), ("b", 10.0, 10.0, 0.0, 0.0, 1.0),
                            ("b", 20.0, 10.0, 20.0, 0.0, 1.0)])  # fmt: skip
    p = tg.positions([5.0, 15.0, 30.0])[0]
    np.testing.assert_allclose(p, [[5.0, 0.0], [10.0, 10.0], [10.0, 30.0]], atol=1e-12)
    np.testing.assert_allclose(tg.velocities(15.0)[0, 0], [0.0, 2.0])


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ([("c", 5.0, 0, 0, 0, 1), ("c", 5.0, 1, 1, 0, 1)], "times must increase"),
        ([("d", 0.0, 0, 0, 0, -1)], "negative"),
        ([("e", 0.0, float("nan"), 0, 0, 1)], "finite"),
    ],
)
def test_bad_target_rows_are_one_line_naming_the_target(rows, message):
    with pytest.raises(ValueError, match=message) as err:
        Targets.from_rows(rows)
    assert "\n" not in str(err.value) and rows[0][0] in str(err.value)


def test_a_traffic_file_in_px_converts_its_speeds_with_the_map_scale():
    text = "id,t_s,x,y,cog_deg,sog_mps\nferry,0,100,50,90,4.0\nyacht,0,10,10,0,1\nyacht,60,10,40,0,1\n"
    tg = read_traffic_csv(text, metres_per_px=2.0)
    assert tg.ids == ("ferry", "yacht")
    np.testing.assert_allclose(tg.positions(30.0)[:, 0], [[160.0, 50.0], [10.0, 25.0]])  # 4 m/s = 2 px/s


@pytest.mark.parametrize(
    ("text", "scale", "message"),
    [
        ("", 2.0, "is empty"),
        ("id,t_s,lat,lon,cog_deg,sog_kn\na,0,50.1,-1.2,90,8\n", 2.0, "georeferenced map"),
        ("id,time,x,y\n", 2.0, "the header must be"),
        ("id,t_s,x,y,cog_deg,sog_mps\na,0,1,1,90,4\n", None, "needs a scale"),
        ("id,t_s,x,y,cog_deg,sog_mps\na,0,1,1,90\n", 2.0, "line 2: 5 values"),
        ("id,t_s,x,y,cog_deg,sog_mps\na,0,1,one,90,4\n", 2.0, "line 2: t_s, x, y"),
        ("id,t_s,x,y,cog_deg,sog_mps\na,9,1,1,90,4\na,3,1,1,90,4\n", 2.0, "target a: its rows' times"),
    ],
)
def test_a_bad_traffic_file_is_one_line(text, scale, message):
    with pytest.raises(ValueError, match=message) as err:
        read_traffic_csv(text, metres_per_px=scale, source="t.csv")
    assert "\n" not in str(err.value) and str(err.value).startswith("t.csv")


# ---------------------------------------------------------------- Imazu
def test_there_are_22_imazu_situations_of_one_two_and_three_targets():
    counts = [len(IMAZU[k]) for k in range(1, 23)]
    assert counts == [1] * 4 + [2] * 8 + [3] * 10


@pytest.mark.parametrize("number", range(1, 23))
def test_every_imazu_target_meets_the_own_ship_at_one_point_and_time(number):
    s = imazu_situation(number, own_speed=5.0, tcpa_s=600.0, meet=(3000.0, 4000.0))
    own_v = velocity(s.own_course_deg, s.own_speed)
    for k in range(len(s.targets.ids)):
        p0, v0 = s.targets.positions(0.0)[k, 0], s.targets.velocities(0.0)[k, 0]
        d, t = closest_approach(s.own_start, own_v, p0, v0)
        assert d == pytest.approx(0.0, abs=1e-6) and t == pytest.approx(600.0)
        np.testing.assert_allclose(s.targets.positions(600.0)[k, 0], s.meet, atol=1e-6)


@pytest.mark.parametrize(
    ("number", "expected"),
    [(1, [Encounter.HEAD_ON]), (2, [Encounter.CROSSING_GIVE_WAY]), (3, [Encounter.OVERTAKING]),
     (4, [Encounter.CROSSING_STAND_ON]), (5, [Encounter.HEAD_ON, Encounter.CROSSING_GIVE_WAY])],
)  # fmt: skip
def test_imazu_encounters_at_the_start_are_the_rules_they_test(number, expected):
    s = imazu_situation(number, own_speed=5.0, tcpa_s=600.0)
    starts = s.targets.positions(0.0)[:, 0]
    courses = [c for c, _ in IMAZU[number]]
    assert [classify(s.own_start, 0.0, p, c) for p, c in zip(starts, courses, strict=True)] == expected


def test_a_situation_that_does_not_exist_is_refused():
    with pytest.raises(ValueError, match="numbered 1 to 22"):
        imazu_situation(23, 5.0, 600.0)


# ---------------------------------------------------------------- judging a route against the rules
def _route(start, speed, turns, t_end=1200.0, dt=10.0):
    """A route from ``start`` heading north at ``speed``, altering course by each ``(t, deg)`` of ``turns`` (+ to
    starboard) at time t: (times, positions)."""
    t = np.arange(0.0, t_end + dt / 2, dt)
    xy, course = [np.array(start, float)], 0.0
    for k in range(1, t.size):
        for when, deg in turns:
            if t[k - 1] <= when < t[k]:
                course += deg
        xy.append(xy[-1] + velocity(course, speed) * dt)
    return t, np.array(xy)


def _judged(number, turns, **rules):
    from usvnav.traffic import Rules, judge

    s = imazu_situation(number, own_speed=5.0, tcpa_s=600.0)
    t, xy = _route(s.own_start, 5.0, turns)
    (first, *_) = judge(t, xy, s.targets, Rules(**rules))
    return first


def test_holding_on_into_a_head_on_target_intrudes_and_fails():
    r = _judged(1, [])
    assert r.encounter is Encounter.HEAD_ON and r.rule == 14 and r.first_risk_t_s == 0.0  # 600 s: the window's edge
    assert r.cpa == pytest.approx(0.0, abs=1e-6) and r.cpa_t_s == pytest.approx(600.0) and r.intruded
    assert r.complies is False and "intruded" in r.why


def test_head_on_a_clear_turn_to_starboard_complies_and_to_port_does_not():
    ok = _judged(1, [(100.0, 45.0)])
    assert not ok.intruded and ok.complies is True and "45 deg to starboard" in ok.why
    port = _judged(1, [(100.0, -45.0)])
    assert not port.intruded and port.complies is False and "to port" in port.why
    timid = _judged(1, [(100.0, 10.0)])  # clear of the domain, but not an apparent alteration (rule 8)
    assert not timid.intruded and timid.complies is False and "apparent" in timid.why


def test_give_way_must_pass_astern_not_ahead():
    astern = _judged(2, [(100.0, 60.0)])  # the target comes from starboard heading west: turn to starboard
    assert astern.encounter is Encounter.CROSSING_GIVE_WAY and astern.rule == 16
    assert astern.complies is True, astern.why
    ahead = _judged(2, [(100.0, -60.0)])  # to port: across the target's bow
    assert ahead.complies is False and ("crossed ahead" in ahead.why or "intruded" in ahead.why), ahead.why


def test_stand_on_must_keep_its_course_until_it_can_judge_the_give_way_vessel():
    early = _judged(4, [(100.0, 40.0)])  # the target on the port side: the own ship stands on
    assert early.encounter is Encounter.CROSSING_STAND_ON and early.rule == 17
    assert early.complies is False and "before it could judge" in early.why, early.why
    # a give-way target that does its duty: it turns away to its starboard at 200 s; the own ship holds on
    s = imazu_situation(4, own_speed=5.0, tcpa_s=600.0)
    (x0, y0), turn_at = s.targets.positions(0.0)[0, 0], 200.0
    x1, y1 = np.array([x0, y0]) + velocity(45.0, 5.0) * turn_at
    dutiful = Targets.from_rows([("T1", 0.0, x0, y0, 45.0, 5.0), ("T1", turn_at, x1, y1, 135.0, 5.0)])
    from usvnav.traffic import judge

    t, xy = _route(s.own_start, 5.0, [])
    (r,) = judge(t, xy, dutiful)
    assert r.encounter is Encounter.CROSSING_STAND_ON and not r.intruded and r.complies is True, r.why


def test_overtaking_keeps_clear_or_fails():
    passing = _judged(3, [(100.0, 30.0)])
    assert passing.encounter is Encounter.OVERTAKING and passing.complies is True and not passing.intruded
    assert _judged(3, []).complies is False


def test_a_target_that_never_closes_is_no_encounter():
    from usvnav.traffic import judge

    far = Targets.from_rows([("far", 0.0, 5000.0, 0.0, 0.0, 5.0)])  # 5 km abeam, the same course and speed
    t, xy = _route((0.0, 0.0), 5.0, [])
    (r,) = judge(t, xy, far)
    assert r.encounter is None and r.complies is None and r.cpa == pytest.approx(5000.0)


def test_the_route_cpa_is_exact_between_samples():
    from usvnav.traffic import judge

    # a target crossing the own track between two samples: the CPA is inside the segment, not at a sample
    tg = Targets.from_rows([("x", 0.0, -25.0, 15.0, 90.0, 10.0)])  # west to east along y = 15, at x = 0 at 2.5 s
    t, xy = np.array([0.0, 10.0]), np.array([[0.0, 0.0], [0.0, 60.0]])  # north at 6 m/s: y = 15 at t = 2.5 s
    (r,) = judge(t, xy, tg)
    assert r.cpa == pytest.approx(0.0, abs=1e-9) and r.cpa_t_s == pytest.approx(2.5)
