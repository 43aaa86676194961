"""The paper's experiments as named scenarios (data, not logic): the task and the settings that make each one."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from usvnav.training.config import TrainConfig, resolve_config


@dataclass(frozen=True)
class NamedScenario:
    """One paper experiment: the task and the settings (of :class:`usvnav.training.config.TrainConfig`, by name) that
    make it, over the task's defaults."""

    name: str
    figure: str
    kind: str
    description: str
    settings: Mapping[str, Any] = field(default_factory=dict)
    """Settings by name (``map``, ``speed``, ``mode``, ``random_start``, learning aids); the rest stay default."""

    @property
    def map(self) -> str:
        return str(self.settings["map"])

    @property
    def speed(self) -> float:
        return float(self.settings["speed"])

    @property
    def mode(self) -> str | None:
        mode = self.settings.get("mode")
        return None if mode is None else str(mode)

    def settings_for(self, algo: str | None) -> dict[str, Any]:
        """The settings that make this scenario for the learner ``algo`` (None: the default, DQN): SAC on a
        formation scenario adds :data:`SAC_FORMATION_AIDS` where the scenario has none of its own."""
        extra = SAC_FORMATION_AIDS if algo == "sac" and self.kind == "formation" else {}
        return {**extra, **self.settings}


FORMATION_SPEED = 30.0
"""px/step of the formation scenarios. The paper's 50 px/step with turns of at most 10 deg/step means a turning
radius of 286 px, over half the 500 px map: on the 3- and 5-obstacle maps no collision-free path exists for the
rigid triangle at all (a breadth-first search over all heading sequences finds none, tests/test_formation.py),
while at 30 px/step (radius 172 px) one does. The paper presets keep 50 px/step."""

DENSE_SPEED = 20.0
"""px/step of both formations on the dense map (Fig. 12(d), 14(d)). At 30 px/step (a 172 px turning radius
between blobs about 100 px apart) no trajectory the flexible scenario's shield allows from the start arrives in
shape: a complete search (``benchmarks/formation_reachability.py``) finds 90 arrivals, every one a column squeezed
against the map edge in the goal's corner, the closest 0.5 px out of range; so no policy could learn it. At 20
px/step (115 px) most of a 5,000-state beam's arrivals re-form and arrive in shape
(docs/results/formation_reachability.md). The harbours use the same speed."""

FLEXIBLE_PROGRESS = 0.005
"""Geodesic progress reward per px of the flexible-formation scenarios (0.1-0.15 per step at 20-30 px/step, below
the -0.25 of one broken position rule)."""
FLEXIBLE_SHIELD = 3
"""Safety-shield lookahead (steps) of the flexible-formation scenarios."""
NARROW_VIABILITY = 25
"""Horizon (steps) of the viability lattice behind the shield of the flexible scenarios that thread narrow gaps
(the dense map, the Portsmouth entrance): each follower must have clear water for as long as the leader's
turning-limited time to go (about 22 steps from the start), capped here. On the 1-, 3- and 5-obstacle maps the
3-step shield alone trains and the lattice lengthened the path (docs/results/formation_learning_aids.md)."""


FLEXIBLE_SHAPE: dict[str, Any] = {
    "observation": "relative",
    "shape_nominal": -0.5,
    "arrival_in_shape": 10.0,
    "lr": 3e-3,
    "shape_shield": "rigid",
}
"""What makes the flexible formation keep and regain its shape (docs/results/flexible_reform.md): the shield keeps
the shape outside the narrows (in shape, only joint actions that stay in range and do not spread the headings,
unless none is safe; out of shape, at least 5 px of range error closed a step where possible), the followers in
the leader's frame in the observation, a graded pull towards the start triangle's pair distances (-0.5 per unit of
summed error, each pair's error a fraction of its range's maximum), +10 for arriving in shape, and a learning rate
of 0.003 (at 0.01 the greedy policy kept and lost the shape from one evaluation to the next)."""
PAPER_MAP_MARGIN: dict[str, int] = {"simple": 10, "intermediate": 10, "complex": 3, "dense": 3}
"""px of land the shield keeps clear on the paper's maps, where Fig. 14 asks a larger safety margin than the fixed
shape's and at least 3 px: the fixed triangle starts 10 px from the map edge, so where the water allows, 10 px (on
the 1- and 3-obstacle maps every seed then keeps 10.0 px, session 17); on the 5-obstacle map 10 px left the shield
without a choice in the gaps (1.6 px on seed 1), so 3 px there, and on the dense map (without a margin every seed
ran 0.7-0.9 px from the map edge; with 3 px, 3.3-4.0 px, session 18). Not on the harbours (Portsmouth's route
passes 2 px from land)."""
FLEXIBLE_AIDS: dict[str, Any] = {"progress": FLEXIBLE_PROGRESS, "shield": FLEXIBLE_SHIELD, **FLEXIBLE_SHAPE}
"""Every flexible scenario's additions to the paper's MDP and learner."""


def _formation(fig: int, letter: str, map_name: str, mode: str) -> NamedScenario:
    speed = DENSE_SPEED if map_name == "dense" else FORMATION_SPEED
    settings: dict[str, Any] = {"map": map_name, "speed": speed, "mode": mode}
    if mode == "flexible":
        settings.update(FLEXIBLE_AIDS)
        if map_name in ("complex", "dense"):  # exploring starts where the scenario start alone did not train
            settings["random_start"] = True
        if map_name == "dense":
            settings["viability"] = NARROW_VIABILITY
            # Fig. 14(d)'s rule (issue 13) asks arrival in shape and re-forming, not the share in shape between
            # the blobs, where the followers may keep apart longer; the share is reported.
            settings["min_in_shape_outside_narrows"] = 0.0
        settings["shield_margin"] = PAPER_MAP_MARGIN[map_name]
        # and a run solves only keeping it (the shield keeps it only where it has a choice: 14(b) seed 7 solved
        # 4.6 px from land without this, 10.0 with it)
        settings["solve_clearance_px"] = float(PAPER_MAP_MARGIN[map_name])
    return NamedScenario(
        f"fig{fig}{letter}", f"Fig. {fig}({letter})", "formation", f"formation, {mode} shape, map {map_name}", settings
    )


# Real harbours (20 px = 260-320 m per step): from the scenario start alone the formations collide, so these
# train from exploring starts (docs/results/random_start_formation_runs.md).
_HARBOUR = {"speed": 20.0, "random_start": True}

SCENARIOS: dict[str, NamedScenario] = {
    s.name: s
    for s in (
        *(
            NamedScenario(f"fig10{letter}", f"Fig. 10({letter})", "single", f"single USV, {what}, {v:g} px/step",
                          {"map": m, "speed": v})
            for letter, m, what, v in (
                ("a", "simple", "1 obstacle", 30.0),
                ("b", "intermediate", "3 obstacles", 30.0),
                ("c", "complex", "complex map", 30.0),
                ("d", "complex", "complex map", 50.0),
            )
        ),
        *(
            _formation(fig, letter, m, mode)
            for fig, mode in ((12, "fixed"), (14, "flexible"))
            for letter, m in zip("abcd", ("simple", "intermediate", "complex", "dense"))
        ),
        NamedScenario(
            "fig16", "Fig. 16", "formation", "flexible formation through the Portsmouth Harbour entrance",
            {"map": "portsmouth", **_HARBOUR, "mode": "flexible", **FLEXIBLE_AIDS, "viability": NARROW_VIABILITY},
        ),
        NamedScenario(
            "fig17a", "Fig. 17 (fixed)", "formation", "fixed formation around the Plymouth breakwater",
            {"map": "plymouth", **_HARBOUR, "mode": "fixed"},
        ),
        NamedScenario(
            "fig17b", "Fig. 17 (flexible)", "formation", "flexible formation around the Plymouth breakwater",
            {"map": "plymouth", **_HARBOUR, "mode": "flexible", **FLEXIBLE_AIDS},
        ),
    )
}  # fmt: skip


def scenario(name: str) -> NamedScenario:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known scenarios: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


SAC_FORMATION_AIDS: dict[str, Any] = {"viability": NARROW_VIABILITY}
"""What the formation scenarios add for SAC (``algo`` "sac") where they do not have it already: the viability
lattice behind the shield on every map, fixed shape and flexible. DQN's shield masks its TD target too, so it learns
the values of allowed actions only and steers clear of the states from which the shield's lookahead has no safe
continuation; SAC learns with the shield as part of the environment, and with the lookahead alone its greedy
triangle ran into such a state and collided 5 steps from the start (Fig. 14(b)-(c) every seed, 12(b) one of three).
With the lattice those states are not entered (docs/results/sac_formation.md)."""


def scenario_config(name: str, preset_name: str | None = None, **settings: Any) -> TrainConfig:
    """The resolved config of a named paper scenario (with :data:`SAC_FORMATION_AIDS` for SAC on a formation),
    then ``settings`` (by name; None values are ignored)."""
    sc = scenario(name)
    return resolve_config(sc.kind, preset_name, {**sc.settings_for(settings.get("algo")), **settings})
