"""The search over a formation's shield-allowed joint actions (usvnav.planners.formation_search) and the core's
branches it steps on: complete against a brute-force enumeration, its arrivals real, branches independent."""

from __future__ import annotations

import dataclasses

import numpy as np

from usvnav.envs import make_core
from usvnav.envs.formation import JOINT_TABLE, VESSEL_ACTIONS_RAD
from usvnav.experiments.scenarios import scenario_config
from usvnav.maps import load_map
from usvnav.planners.formation_search import formation_search


def _scenario_core(name: str, **env: object):
    cfg = scenario_config(name)
    core = make_core(dataclasses.replace(cfg.env, **env), load_map(cfg.map), 1, autoreset=False)
    core.reset_envs(np.array([0]), start=core.scenario.start)
    return core


def test_a_branch_steps_on_copies_and_leaves_the_core_as_it_was():
    core = _scenario_core("fig14d")
    before = {k: v.copy() for k, v in core.state_arrays().items()}
    sim = core.branch(np.zeros(4, np.intp))
    assert sim.num_envs == 4 and np.array_equal(sim.mask, np.repeat(core.mask, 4, axis=0))
    sim.step(np.array([0, 13, 26, 4]))
    for k, v in core.state_arrays().items():
        assert np.array_equal(v, before[k]), k
    assert len({tuple(np.round(p, 6)) for p in sim.x}) == 4  # four different joint actions, four states


def _brute_force_states(core, depth: int) -> list[int]:
    """Distinct states (to 0.5 px and 0.01 rad) per depth reached by every allowed joint action sequence, one
    joint action at a time from scratch (no merging along the way)."""
    frontier, counts = [core], []
    for _ in range(depth):
        nxt, keys = [], set()
        for node in frontier:
            for a in np.flatnonzero(node.mask[0]):
                child = node.branch(np.zeros(1, np.intp))
                out = child.step(np.array([a]))
                if out.collision[0] or out.success[0] or out.truncated[0]:
                    continue
                key = tuple(np.round(np.r_[child.x[0], child.y[0]] / 0.5).astype(int)) + tuple(
                    np.round(child.phi[0] / 0.01).astype(int)
                )
                if key not in keys:
                    keys.add(key)
                    nxt.append(child)
        frontier, counts = nxt, counts + [len(nxt)]
    return counts


def test_the_search_is_complete_against_a_brute_force_enumeration_on_the_dense_map():
    core = _scenario_core("fig14d", max_steps=4)
    found = formation_search(core, width=10**6)
    assert found.complete
    assert found.states_per_depth[:3] == _brute_force_states(core, 3)
    assert found.arrivals == []  # the goal is 20+ steps away


def test_every_arrival_is_a_real_collision_free_route_into_the_goal_and_solves_on_the_one_obstacle_map():
    core = _scenario_core("fig14a")
    found = formation_search(core, width=200)
    assert not found.complete and found.solving  # a beam, and it finds the triangle's route
    path = found.solving[0]
    # replay: each step's turns are within the limit and the physics reproduces the next poses exactly
    replay = core.branch(np.zeros(1, np.intp))
    for t in range(len(path) - 1):
        turn = np.angle(np.exp(1j * (path[t + 1, :, 2] - path[t, :, 2])))
        a = np.flatnonzero(np.all(np.isclose(VESSEL_ACTIONS_RAD[JOINT_TABLE], turn, atol=1e-9), axis=1))
        assert a.size == 1 and replay.mask[0, a[0]]
        out = replay.step(a)
        assert not out.collision[0]
        assert np.allclose(np.c_[replay.x[0], replay.y[0]], path[t + 1, :, :2])
    assert out.success[0] and core.solves(True, path)
