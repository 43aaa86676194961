"""usvnav's formation-shape additions to the flexible MDP, hand-computed: the graded range and nominal errors, the
arrival-in-shape bonus, the clearance term, and the relative observation (invariant under moving the scene)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from test_formation import step_once, water
from usvnav.envs.formation import FormationConfig, FormationCore, FormationRewardConfig
from usvnav.maps import OccupancyGrid, Scenario

# Joint action 21 from the leader (100, 100) heading east, followers at (70, 90) and (90, 130): the vessels reach
# (129.544233, 105.209445), (100, 90), (119.544233, 124.790555); pair distances 33.229338, 21.986811, 39.904382.
D = np.array([33.22933804, 21.98681066, 39.90438224])
NOMINAL = np.array([math.hypot(30, 10), math.hypot(30, 10), math.hypot(20, 40)])  # the start triangle's


def rewards(**kw):
    return {"rewards": FormationRewardConfig(**kw), "mode": "flexible"}


def test_nominal_error_hand_computed():
    _, t = step_once(21, **rewards(shape_nominal=-0.2))
    expected = -0.2 * float((np.abs(D - NOMINAL) / np.array([45.0, 45.0, 65.0])).sum())  # -0.2 * 0.323941
    assert t["shape_nominal"] == pytest.approx(expected, abs=1e-9)
    assert t["shape_error"] == 0.0  # every pair in range
    _, t = step_once(13, **rewards(shape_nominal=-0.2))
    assert t["shape_nominal"] == pytest.approx(0.0, abs=1e-12)  # straight on together: the triangle translates


def test_shape_terms_scaled_in_the_narrows_only():
    """Walls along rows 84 and 132: after joint action 21 the water abeam the leader (129.54, 105.21, heading
    10 deg) is 20.5 px to starboard (to y = 85) and 27.2 px to port (to y = 132): 47.7 px < D3 max, the narrows;
    the shape terms are then multiplied by ``shape_in_narrows``. In open water the factor never applies."""
    occ = np.zeros((300, 300), bool)
    occ[84, :] = occ[132, :] = True
    channel = OccupancyGrid(occ, "channel")
    full = step_once(21, grid=channel, goal=(280.0, 110.0), **rewards(shape_nominal=-0.2, shape_error=-0.5))[1]
    half = step_once(
        21, grid=channel, goal=(280.0, 110.0), **rewards(shape_nominal=-0.2, shape_error=-0.5, shape_in_narrows=0.25)
    )[1]
    expected = -0.2 * float((np.abs(D - NOMINAL) / np.array([45.0, 45.0, 65.0])).sum())
    assert full["shape_nominal"] == pytest.approx(expected, abs=1e-9)
    assert half["shape_nominal"] == pytest.approx(0.25 * expected, abs=1e-9)
    assert step_once(21, **rewards(shape_nominal=-0.2, shape_in_narrows=0.0))[1]["shape_nominal"] == pytest.approx(
        expected, abs=1e-9
    )
    with pytest.raises(ValueError, match="shape_in_narrows"):
        FormationRewardConfig(shape_in_narrows=1.5)


def test_position_rules_in_the_leader_frame():
    """The start triangle turned rigidly with the leader: the paper's map-frame rules break beyond -55 deg (follower
    2 falls below follower 1 at -67 deg; two rules at +90), the leader-frame rules never; heading east both agree."""
    from usvnav.envs.formation import POSITION_RULES, broken_rules

    offsets = np.array([[0.0, 0.0], [-30.0, -10.0], [-10.0, 30.0]])
    for deg, in_map in ((0, 0), (-45, 0), (-67, 1), (-90, 1), (90, 2), (180, 3)):
        th = math.radians(deg)
        turned = offsets @ np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]).T
        x, y = turned[None, :, 0], turned[None, :, 1]
        assert broken_rules(x, y, POSITION_RULES)[0] == in_map, deg
        assert broken_rules(x, y, POSITION_RULES, np.array([th]))[0] == 0, deg
    east = {k: step_once(21, position_frame=k, **rewards())[1]["formation_position"] for k in ("map", "leader")}
    assert east["map"] == east["leader"]


def test_headings_apart_costs_only_when_the_headings_differ():
    assert step_once(21, **rewards(headings_apart=-0.1))[1]["action"] == pytest.approx(-0.1)  # turns 10, 0, -10
    assert step_once(13, **rewards(headings_apart=-0.1))[1]["action"] == 0.0  # all straight on
    assert step_once(21, **rewards())[1]["action"] == 0.0  # off by default in the flexible mode


def test_range_error_counts_only_outside_the_range():
    # D2 = (25, 45): leader - follower 2 at 21.986811 px is 3.013189 px short, / 45.
    _, t = step_once(21, ranges=((20, 45), (25, 45), (30, 65)), **rewards(shape_error=-0.5))
    assert t["shape_error"] == pytest.approx(-0.5 * (25.0 - D[1]) / 45.0, abs=1e-9)


def test_arrival_in_shape_bonus_only_in_shape():
    # The goal square 10 px half-width centred 30 px ahead of the leader: straight on arrives, in shape.
    _, t = step_once(13, goal=(130.0, 100.0), **rewards(arrival_in_shape=10.0))
    assert t["terminal"] == 20.0 and t["arrival_in_shape"] == 10.0
    # Joint action 21 also arrives (the leader at (129.54, 105.21)), but with D1 = (20, 33) leader - follower 1 at
    # 33.23 px is out of range: no bonus.
    out_of_range = {"ranges": ((20, 33), (20, 45), (30, 65))}
    _, t = step_once(21, goal=(130.0, 100.0), **out_of_range, **rewards(arrival_in_shape=10.0))
    assert t["terminal"] == 20.0 and t["arrival_in_shape"] == 0.0


def test_clearance_term_hand_computed():
    # A wall in column 140 (x in [140, 141]), rows 50..149: after straight on, the leader at x = 130 is 10 px off,
    # follower 2 at x = 120 is 20 px off, follower 1 at x = 100 is 40 px off; margin 12 px: only the leader counts.
    _, t = step_once(13, grid=water((140, 50, 150)), **rewards(clearance=-0.5, clearance_px=12.0))
    assert t["clearance"] == pytest.approx(-0.5 * (1.0 - 10.0 / 12.0), abs=1e-9)
    _, t = step_once(13, grid=water((140, 50, 150)), **rewards(clearance=-0.5, clearance_px=6.0))
    assert t["clearance"] == 0.0


def relative_obs(start, offsets):
    occ = np.zeros((400, 400), bool)
    grid = OccupancyGrid(occ, "w", Scenario(start, (380.0, 380.0), 10.0))
    core = FormationCore(grid, 1, FormationConfig(observation="relative", offsets=offsets), autoreset=False)
    core.reset_envs(np.arange(1))
    return core, core.observe()[0]


def test_relative_observation_hand_computed():
    core, obs = relative_obs((200.0, 200.0, 0.0), ((-30.0, -10.0), (-10.0, 30.0)))
    assert obs.shape == (core.obs_dim,) == (21,)
    # Heading east: follower 1 is 30 px behind and 10 px to starboard, follower 2 10 px behind and 30 px to port;
    # all / D3 max (65 px). Same headings; the start triangle is in range (errors 0).
    np.testing.assert_allclose(obs[9:13], np.array([-30.0, -10.0, -10.0, 30.0]) / 65.0, atol=1e-7)
    np.testing.assert_allclose(obs[13:18], 0.0, atol=1e-7)
    lo, hi = core.observation_bounds()
    assert lo.shape == hi.shape == obs.shape and np.all((lo <= obs) & (obs <= hi))


def test_relative_features_do_not_move_with_the_scene():
    # The same triangle turned by 90 deg (offsets rotated with the heading) and moved: the relative features and
    # the range errors are the same (the paper's 9 absolute features are not).
    _, east = relative_obs((200.0, 200.0, 0.0), ((-30.0, -10.0), (-10.0, 30.0)))
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
    turned = tuple((c * dx - s * dy, s * dx + c * dy) for dx, dy in ((-30.0, -10.0), (-10.0, 30.0)))
    core = FormationCore(
        OccupancyGrid(np.zeros((400, 400), bool), "w", Scenario((150.0, 120.0, math.pi / 2), (380.0, 380.0), 10.0)),
        1, FormationConfig(observation="relative", offsets=turned, position_rules=()), autoreset=False,
    )  # fmt: skip
    core.reset_envs(np.arange(1))
    north = core.observe()[0]
    np.testing.assert_allclose(north[9:18], east[9:18], atol=1e-6)
    assert not np.allclose(north[:9], east[:9])
