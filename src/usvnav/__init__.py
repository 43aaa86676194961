"""usvnav: deep-reinforcement-learning path planning for unmanned surface vehicles (Zhou et al., IEEE Access 2019).

The public API (:mod:`usvnav.api`), re-exported here and imported on first use, so that ``import usvnav`` stays
light::

    import usvnav
    route = usvnav.plan("poole")                    # the shipped generalist on Poole's own mission
    print(route.success, route.length_m, route.min_clearance_m)

Importing the package registers the Gymnasium environments ``usvnav/SingleUSV-v0``, ``usvnav/FormationUSV-v0``
and ``usvnav/Generalist-v0`` (each with its native vector env); nothing of them is built until ``gymnasium.make``.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from usvnav.registration import register_envs

__version__ = "0.1.0"

_EXPORTS = {
    "load_map": "usvnav.api",
    "load_policy": "usvnav.api",
    "plan": "usvnav.api",
    "train": "usvnav.api",
    "train_config": "usvnav.api",
    "Run": "usvnav.api",
    "METHODS": "usvnav.api",
    "Route": "usvnav.planners.route",
    "LatLon": "usvnav.maps.grid",
    "OccupancyGrid": "usvnav.maps.grid",
    "Scenario": "usvnav.maps.grid",
    "MapError": "usvnav.maps.grid",
    "Policy": "usvnav.learners.base",
    "TrainConfig": "usvnav.training.config",
    "RunError": "usvnav.training.runs",
}
"""Public name -> the module that defines it."""

__all__ = [
    "METHODS",
    "LatLon",
    "MapError",
    "OccupancyGrid",
    "Policy",
    "Route",
    "Run",
    "RunError",
    "Scenario",
    "TrainConfig",
    "load_map",
    "load_policy",
    "plan",
    "register_envs",
    "train",
    "train_config",
]

if TYPE_CHECKING:  # pragma: no cover
    from usvnav.api import METHODS, Run, load_map, load_policy, plan, train, train_config
    from usvnav.learners.base import Policy
    from usvnav.maps.grid import LatLon, MapError, OccupancyGrid, Scenario
    from usvnav.planners.route import Route
    from usvnav.training.config import TrainConfig
    from usvnav.training.runs import RunError


SUBPACKAGES = ("api", "cli", "envs", "evaluation", "experiments", "io", "learners", "maps", "planners", "sea",
               "stats", "training", "validate")  # fmt: skip
"""The package's modules reachable as attributes (``usvnav.envs.make_core``), each imported on first use."""


def __getattr__(name: str) -> Any:
    """PEP 562: import the module behind a public name, or a subpackage, when it is first used."""
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
    elif name in SUBPACKAGES:
        value = import_module(f"usvnav.{name}")
    else:
        raise AttributeError(f"module 'usvnav' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*__all__, *SUBPACKAGES, "__version__"})


register_envs()
