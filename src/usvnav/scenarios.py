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


SCENARIOS: dict[str, NamedScenario] = {
    s.name: s
    for s in (
        NamedScenario("fig10a", "Fig. 10(a)", "single", "simple", 30.0, "single USV, 1 obstacle, 30 px/step"),
        NamedScenario("fig10b", "Fig. 10(b)", "single", "intermediate", 30.0, "single USV, 3 obstacles, 30 px/step"),
        NamedScenario("fig10c", "Fig. 10(c)", "single", "complex", 30.0, "single USV, complex map, 30 px/step"),
        NamedScenario("fig10d", "Fig. 10(d)", "single", "complex", 50.0, "single USV, complex map, 50 px/step"),
    )
}


def scenario(name: str) -> NamedScenario:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known scenarios: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]
