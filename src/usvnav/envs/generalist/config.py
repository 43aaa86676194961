"""The generalist task's configuration: its rewards, its sensor fan and every setting of :class:`GeneralistConfig`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.single import SINGLE_ACTIONS_DEG
from usvnav.sea.kinematics import wrap_angle
from usvnav.validate import MAX_EPISODE_STEPS, MAX_STEP_PX, check_literals, check_rewards, positive_int

FloatArray = NDArray[np.float64]
PROGRESS_CAP = 2.0
"""Largest progress (in step lengths) one step can earn or lose."""
EVAL_MAP_SEED = 1_000_000
"""Seeds of the generated maps evaluated during training start here, far from any training seed."""
EVAL_POOL_SEED = 12345
MAX_RAYS = 1024
"""Most range readings of the sensor fan (a third of a degree apart)."""


@dataclass(frozen=True)
class GeneralistRewardConfig:
    """Coefficients of the generalist's reward."""

    terminal: float = 10.0
    """Reward on entering the goal area."""
    collision: float = -10.0
    """Reward on touching land or leaving the map."""
    progress: float = 1.0
    """Reward per step length gained on the geodesic distance to the goal area."""
    step_cost: float = -0.05
    """Reward of every step (a time cost)."""

    def __post_init__(self) -> None:
        check_rewards(self, "generalist reward")
        if self.terminal <= 0 or self.collision >= 0 or self.progress < 0 or self.step_cost > 0:
            raise ValueError("generalist rewards need terminal > 0, collision < 0, progress >= 0, step_cost <= 0")


@dataclass(frozen=True)
class GeneralistConfig:
    """Everything that defines the generalist's task besides its maps."""

    kind: ClassVar[str] = "generalist"
    uses_map: ClassVar[bool] = False
    """The generalist makes its own maps (generated) and missions."""
    max_turn_deg: ClassVar[float] = 60.0

    speed: tuple[float, float] = (15.0, 50.0)
    """Surge speed (px per step) of each episode: uniform between the two (equal: one speed). The vessel
    observes its speed, so one policy serves every speed in the range."""
    max_steps: int = 200
    """Episode truncation length in steps."""
    n_rays: int = 24
    """Range readings over 360 deg, in bearing order counter-clockwise from dead ahead (see ``sensor_fan``)."""
    sensor_fan: Literal["actions", "uniform"] = "actions"
    """Where the rays point: ``actions`` puts 13 of them on the bearings of the 13 heading changes (-60..+60 deg
    by 10: the water each move sails into, which the shield reads off the same rays) and spreads the other
    ``n_rays - 13`` evenly over the rear 240 deg (20 deg apart at 24 rays); ``uniform`` spreads all evenly
    (usvnav 0.1's generalist)."""
    sensor_range: float = 120.0
    """Range (px) of the range sensor."""
    chart: bool = True
    """Also observe the chart: the fast-marching geodesic's descent direction and distance to go (what a vessel
    knows from its chart; off: range sensors and the goal only)."""
    shield: int = 2
    """Safety shield with this many steps of lookahead (0: off): publish the action mask of the heading changes
    after which some sequence of ``shield - 1`` further moves stays clear of land too (exact: see
    :func:`shield_moves`); learners act and bootstrap among those. A 1-step shield lets a vessel sail into a
    pocket from which every move collides; 2 steps see the pocket coming. Where no move keeps clear that long,
    the shortest lookahead that leaves some is used, and at worst the moves reaching farthest. (Configs written
    before, with ``shield: true`` / ``false``, read as 1 / 0.)"""
    clearance: int = 0
    """Clearance (px) the shield keeps from land where it can: it judges moves against land grown by this many
    px (whole cells, a square around each land cell, so any point outside is at least that far from land), and
    where no move keeps the margin (inside it already, or a channel narrower than twice it) the plain shield
    decides. 0: moves may pass land at any distance above the collision test's."""
    goal_half: float = 10.0
    """Half-size (px) of the goal areas."""
    mission_px: tuple[float, float] = (40.0, 400.0)
    """Geodesic length (px) of the missions drawn: least and most."""
    goals_per_map: int = 4
    """Goals per map in the mission pool."""
    train_maps: int = 192
    """Generated maps trained on: seeds ``map_seed`` .. ``map_seed + train_maps - 1`` (the five families a seed
    draws from)."""
    ria_maps: int = 0
    """Ria maps trained on besides (drowned valleys with dead-end creeks, :mod:`usvnav.maps.procedural`): seeds
    ``map_seed`` .. ``map_seed + ria_maps - 1`` of the ``ria`` family (measured: docs/measurements/generalist.md,
    "Ria maps")."""
    map_size: int = 256
    """Side (px) of the generated maps."""
    map_seed: int = 0
    """First seed of the training maps."""
    eval_maps: int = 16
    """Generated maps of the greedy evaluation during training, seeds from ``EVAL_MAP_SEED`` on (never trained
    on)."""
    eval_missions: int = 256
    """Missions of each greedy evaluation during training (fixed: the same ones every time)."""
    solve_rate: float = 0.97
    """A greedy evaluation solves the task when this fraction of its missions arrives collision-free."""
    rewards: GeneralistRewardConfig = field(default_factory=GeneralistRewardConfig)
    """Reward coefficients."""

    def __post_init__(self) -> None:
        if isinstance(self.shield, bool) or not isinstance(self.shield, int) or not 0 <= self.shield <= 4:
            raise ValueError(f"shield must be a lookahead of 0 to 4 steps, got {self.shield!r}")
        lo, hi = self.speed
        if not (0 < lo <= hi <= 200):
            raise ValueError(f"speed must be least <= most px per step in (0, 200], got {self.speed!r}")
        positive_int("max_steps", self.max_steps, maximum=MAX_EPISODE_STEPS)
        positive_int("n_rays", self.n_rays, maximum=MAX_RAYS)
        check_literals(self)
        if self.sensor_fan == "actions" and self.n_rays < SINGLE_ACTIONS_DEG.size:
            raise ValueError(f"sensor_fan 'actions' needs n_rays >= {SINGLE_ACTIONS_DEG.size}, got {self.n_rays}")
        positive_int("goals_per_map", self.goals_per_map)
        positive_int("clearance", self.clearance, minimum=0, maximum=64)
        if self.clearance and not self.shield:
            raise ValueError("clearance is kept by the shield: set shield >= 1 too")
        if not (math.isfinite(self.sensor_range) and 1 <= self.sensor_range <= MAX_STEP_PX):
            raise ValueError(f"sensor_range must be a number of px in [1, {MAX_STEP_PX}], got {self.sensor_range!r}")
        lo, hi = self.mission_px
        if not (0 <= lo < hi and math.isfinite(hi)):
            raise ValueError(f"mission_px must be 0 <= least < most, got {self.mission_px!r}")
        for name in ("train_maps", "eval_maps", "eval_missions"):
            positive_int(name, getattr(self, name))
        positive_int("ria_maps", self.ria_maps, minimum=0)
        positive_int("map_size", self.map_size, minimum=64)
        if not (math.isfinite(self.goal_half) and 0 < 4 * self.goal_half <= self.map_size):
            raise ValueError(f"goal_half must be a number of px in (0, map_size / 4], got {self.goal_half!r}")
        positive_int("map_seed", self.map_seed, minimum=0)
        if not (isinstance(self.solve_rate, int | float) and 0.0 <= self.solve_rate <= 1.0):
            raise ValueError(f"solve_rate must be in [0, 1], got {self.solve_rate!r}")

    @property
    def obs_dim(self) -> int:
        return self.n_rays + 5 + (3 if self.chart else 0)


def sensor_bearings(n_rays: int, fan: str) -> FloatArray:
    """The bearings (rad, relative to the heading, in (-pi, pi]) of the range sensor's rays (see ``sensor_fan``)."""
    if fan == "uniform":
        return np.asarray(wrap_angle(np.linspace(0.0, 2.0 * math.pi, n_rays, endpoint=False)))
    rear = n_rays - SINGLE_ACTIONS_DEG.size
    back = [60.0 + 240.0 * (j + 1) / (rear + 1) for j in range(rear)]
    deg = [*range(0, 61, 10), *(d if d <= 180.0 else d - 360.0 for d in back), *range(-60, 0, 10)]
    return np.deg2rad(np.array(deg, np.float64))
