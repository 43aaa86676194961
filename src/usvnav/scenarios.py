"""The paper's experiments as named scenarios (data, not logic): map, vessel kind and speed (SPEC 6)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class NamedScenario:
    name: str
    figure: str
    kind: str
    map: str
    speed: float
    description: str
    mode: str | None = None
    random_start: bool = False
    """Train from exploring starts (evaluation is always from the scenario start)."""
    observation: str | None = None
    """Formation observation ("paper" or "sensors"; None: the default, "paper")."""
    shield: int | None = None
    """Formation safety-shield lookahead (None: the default, off)."""
    viability: int | None = None
    """Horizon of the shield's viability table (None: the default, off)."""
    viability_cell: float | None = None
    """Cell size (px) of the viability lattice (None: the default, 3 px)."""
    progress_metric: str | None = None
    """Distance-to-go of the progress term ("geodesic" or "turning"; None: the default, geodesic)."""
    progress: float | None = None
    """Coefficient of the formation's geodesic ``progress`` term (None: the default, off)."""


FORMATION_SPEED = 30.0
"""px/step of the formation scenarios. The paper's 50 px/step with turns of at most 10 deg/step means a turning
radius of 286 px, over half the 500 px map: on the 3- and 5-obstacle maps no collision-free path exists for the
rigid triangle at all (a breadth-first search over all heading sequences finds none, tests/test_formation.py),
while at 30 px/step (radius 172 px) one does. The paper presets keep 50 px/step."""

FLEXIBLE_PROGRESS = 0.005
"""Geodesic progress reward per px of the flexible-formation scenarios (0.1-0.15 per step at 20-30 px/step, below
the -0.25 of one broken position rule)."""
FLEXIBLE_SHIELD = 3
"""Safety-shield lookahead (steps) of the flexible-formation scenarios."""
NARROW_VIABILITY = 25
"""Horizon (steps) of the viability lattice behind the shield of the flexible scenarios that thread narrow gaps
(the dense map, the Portsmouth entrance): each follower must have clear water for as long as the leader's
turning-limited time to go (about 22 steps from the start), capped here. On the 1-, 3- and 5-obstacle maps the
3-step shield alone trains, and the lattice lengthened the path (780 px against 690 px on the 3-obstacle map, with
a 1 px lattice; docs/results/formation_learning_aids.md)."""

SCENARIOS: dict[str, NamedScenario] = {
    s.name: s
    for s in (
        NamedScenario("fig10a", "Fig. 10(a)", "single", "simple", 30.0, "single USV, 1 obstacle, 30 px/step"),
        NamedScenario("fig10b", "Fig. 10(b)", "single", "intermediate", 30.0, "single USV, 3 obstacles, 30 px/step"),
        NamedScenario("fig10c", "Fig. 10(c)", "single", "complex", 30.0, "single USV, complex map, 30 px/step"),
        NamedScenario("fig10d", "Fig. 10(d)", "single", "complex", 50.0, "single USV, complex map, 50 px/step"),
        *(
            NamedScenario(
                f"fig{fig}{letter}",
                f"Fig. {fig}({letter})",
                "formation",
                m,
                FORMATION_SPEED,
                f"formation, {mode} shape, map {m}",
                mode,
                # Exploring starts where the scenario start alone did not train within the budget.
                random_start=mode == "flexible" and m in ("complex", "dense"),
                progress=FLEXIBLE_PROGRESS if mode == "flexible" else None,
                shield=FLEXIBLE_SHIELD if mode == "flexible" else None,
                viability=NARROW_VIABILITY if (mode, m) == ("flexible", "dense") else None,
            )
            for fig, mode in ((12, "fixed"), (14, "flexible"))
            for letter, m in zip("abcd", ("simple", "intermediate", "complex", "dense"))
        ),
        # Real harbours (20 px = 260-320 m per step): from the scenario start alone the formations collide, so
        # these train from exploring starts (README, docs/results/random_start_formation_runs.md).
        NamedScenario(
            "fig16",
            "Fig. 16",
            "formation",
            "portsmouth",
            20.0,
            "flexible formation through the Portsmouth Harbour entrance",
            "flexible",
            random_start=True,
            progress=FLEXIBLE_PROGRESS,
            shield=FLEXIBLE_SHIELD,
            viability=NARROW_VIABILITY,
        ),
        NamedScenario(
            "fig17a",
            "Fig. 17 (fixed)",
            "formation",
            "plymouth",
            20.0,
            "fixed formation around the Plymouth breakwater",
            "fixed",
            random_start=True,
        ),
        NamedScenario(
            "fig17b",
            "Fig. 17 (flexible)",
            "formation",
            "plymouth",
            20.0,
            "flexible formation around the Plymouth breakwater",
            "flexible",
            random_start=True,
        ),
    )
}


def scenario(name: str) -> NamedScenario:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known scenarios: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]
