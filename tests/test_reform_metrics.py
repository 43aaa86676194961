"""The "re-formed" metrics of a formation rollout on hand-built paths: deformations, their causes, the steps back
into shape after the cause is behind, arrival in shape."""

from __future__ import annotations

import numpy as np

from usvnav.envs.gym import make_formation_core
from usvnav.envs.shape import reform_report
from usvnav.evaluation.metrics import formation_metrics
from usvnav.maps import OccupancyGrid, Scenario


def core_on(occ):
    grid = OccupancyGrid(occ, "w", Scenario((100.0, 100.0, 0.0), (380.0, 100.0), 10.0))
    return make_formation_core(1, map=grid)


def path_east(n, f2_out=(), f2_y=170.0):
    """Leader (100 + 20 t, 100), follower 1 (-30, -10) and follower 2 (-10, +30) from it (the nominal triangle:
    pairs 31.6, 31.6, 44.7 px, ranges 20-45, 20-45, 30-65), heading east; at the poses ``f2_out`` follower 2 sits
    at y = ``f2_y`` instead (leader - follower 2 then 71 px: out of range)."""
    path = np.zeros((n, 3, 3))
    for t in range(n):
        x = 100.0 + 20.0 * t
        path[t] = [[x, 100.0, 0.0], [x - 30.0, 90.0, 0.0], [x - 10.0, f2_y if t in f2_out else 130.0, 0.0]]
    return path


def test_an_unforced_deformation_counts_from_its_start():
    core = core_on(np.zeros((200, 400), bool))
    r = formation_metrics(path_east(12, f2_out={3, 4, 5}), core)["reform"]
    assert r["deformations"] == [{"start": 3, "end": 5, "cause": "none", "land_between": False, "steps_to_reform": 3}]
    assert r["arrives_in_shape"] and r["re_formed"]
    assert r["fraction_in_shape_outside_narrows"] == 9 / 12
    assert abs(r["max_pair_distance_px"] - np.hypot(20.0, 80.0)) < 1e-9  # follower 1 to the displaced follower 2


def test_land_between_vessels_is_a_cause_and_the_count_starts_once_it_is_behind():
    occ = np.zeros((200, 400), bool)
    # Crossed by the leader - follower 2 segment at pose 6 (leader x = 220: x = 216.8..217.5 at y = 115..119) and
    # by the follower 1 - follower 2 segment at pose 7 ((210, 90) - (230, 160): x = 217.1..218.3 there).
    occ[115:119, 214:218] = True
    core = core_on(occ)
    r = formation_metrics(path_east(14, f2_out={6, 7, 8, 9}, f2_y=160.0), core)["reform"]
    # The cause is behind from pose 8; in shape again at pose 10: 2 steps.
    assert r["deformations"] == [
        {"start": 6, "end": 9, "cause": "land between vessels", "land_between": True, "steps_to_reform": 2}
    ]
    assert r["re_formed"]


def test_a_split_inside_the_narrows_is_labelled_narrows_and_still_a_split():
    # Fig. 14(c)/(d): the gap between two obstacles is the narrows, and the vessels pass on either side of one
    lo, hi = np.array([20.0, 20.0, 30.0]), np.array([45.0, 45.0, 65.0])
    path = path_east(12, f2_out={3, 4, 5, 6})
    narrows, blocked = np.zeros(12, bool), np.zeros(12, bool)
    narrows[2:6], blocked[4:6] = True, True
    r = reform_report(path, lo, hi, narrows, blocked)
    # both causes last to pose 5: behind from pose 6, in shape again at pose 7
    assert r["deformations"] == [{"start": 3, "end": 6, "cause": "narrows", "land_between": True, "steps_to_reform": 1}]
    blocked[:] = False
    r = reform_report(path, lo, hi, narrows, blocked)
    assert r["deformations"][0]["land_between"] is False and r["deformations"][0]["steps_to_reform"] == 1


def test_a_formation_still_apart_at_the_end_never_re_formed():
    core = core_on(np.zeros((200, 400), bool))
    r = formation_metrics(path_east(10, f2_out={2, 3, 4, 5, 6, 7, 8, 9}), core)["reform"]
    assert r["deformations"] == [
        {"start": 2, "end": 9, "cause": "none", "land_between": False, "steps_to_reform": None}
    ]
    assert not r["arrives_in_shape"] and not r["re_formed"]


def test_slow_re_forming_is_not_re_formed():
    core = core_on(np.zeros((200, 400), bool))
    r = formation_metrics(path_east(14, f2_out=set(range(2, 9))), core)["reform"]
    assert r["deformations"][0]["steps_to_reform"] == 7 and r["arrives_in_shape"] and not r["re_formed"]


def test_the_flexible_solve_rule_asks_every_clause():
    core = core_on(np.zeros((200, 400), bool))
    assert core.config.flexible_solve == "reform" and core.config.min_in_shape_outside_narrows == 0.8
    assert core.solves(True, path_east(15, f2_out={3, 4, 5}))  # re-forms in 3 steps; 12 / 15 poses in shape
    assert not core.solves(False, path_east(15))  # no arrival
    assert not core.solves(True, path_east(12, f2_out={3, 4, 5}))  # 9 / 12 poses in shape < 0.8
    assert not core.solves(True, path_east(40, f2_out=set(range(2, 9))))  # 7 steps to re-form
    assert not core.solves(True, path_east(10, f2_out={9}))  # arrives out of shape
    tall = core_on(np.zeros((300, 400), bool))
    far = path_east(15, f2_out={4}, f2_y=221.0)  # follower 2 132.5 px from follower 1 for one pose: > 2 x D3 max
    assert tall.shape_report(far)["max_pair_distance_px"] > 130.0 and not tall.solves(True, far)
    assert tall.solves(True, path_east(15, f2_out={4}, f2_y=215.0))  # 126.6 px: still together
    arrival = make_formation_core(1, map=core.grid, flexible_solve="arrival")
    assert arrival.solves(True, path_east(10, f2_out={9}))  # usvnav 0.1's rule: the leader's arrival is enough


def test_the_solve_rule_can_ask_for_clearance():
    occ = np.zeros((200, 400), bool)
    occ[60:64, 200:204] = True  # 26 px below follower 1's track (y = 90): its clearance is 26 px
    path = path_east(12)  # every vessel further than that from the map's edges
    grid = OccupancyGrid(occ, "w", Scenario((100.0, 100.0, 0.0), (380.0, 100.0), 10.0))
    assert make_formation_core(1, map=grid, solve_clearance_px=25.0).solves(True, path)
    assert not make_formation_core(1, map=grid, solve_clearance_px=27.0).solves(True, path)
