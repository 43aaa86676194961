"""Which network an unsolved run keeps: the last that solved the task, else the last that at least arrived."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

import usvnav.training.loop as train_mod
from usvnav.training.checkpoint import LoopState
from usvnav.training.loop import GreedyEvaluator


class FakeCore:
    needs_scenario = True

    def __init__(self, outcomes):
        self.outcomes = iter(outcomes)  # (arrives, solves) per evaluation

    def solves(self, success, path):
        return self.current[1]

    def in_shape_fraction(self, path):
        return 1.0


class FakeAgent:
    def __init__(self):
        self.online = SimpleNamespace(state_dict=lambda: {"w": np.array([self.version], np.float32)})
        self.version = 0


def kept_after(outcomes, monkeypatch):
    core, agent, state = FakeCore(outcomes), FakeAgent(), LoopState()

    def rollout(c, a):
        c.current = next(c.outcomes)
        return SimpleNamespace(success=c.current[0], collision=not c.current[0], steps=5, path=None)

    monkeypatch.setattr(train_mod, "greedy_rollout", rollout)
    ev = GreedyEvaluator(core, solved_evals=3)  # type: ignore[arg-type]
    for k in range(len(outcomes)):
        agent.version = k
        ev.evaluate(agent, state, 0.0)  # type: ignore[arg-type]
    return int(ev.kept_policy(agent, state)["w"][0]), state  # type: ignore[arg-type]


def test_the_last_solving_network_beats_a_later_arrival(monkeypatch):
    version, state = kept_after([(True, False), (True, True), (True, False), (False, False)], monkeypatch)
    assert version == 1 and state.best_rank == 2


def test_without_a_solve_the_last_arrival_is_kept(monkeypatch):
    version, state = kept_after([(False, False), (True, False), (True, False), (False, False)], monkeypatch)
    assert version == 2 and state.best_rank == 1


def test_without_any_arrival_the_final_network_is_kept(monkeypatch):
    version, state = kept_after([(False, False), (False, False)], monkeypatch)
    assert version == 1 and state.best_rank == 0
