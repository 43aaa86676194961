"""The batched single-USV MDP (paper III-B): N independent vessels advanced in one array step (README, "The paper,
module by module").

This is the only implementation of the physics and rewards; the Gymnasium env, its vector env and the trainers
are thin wrappers over :class:`SingleUSVCore`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from usvnav.envs import rewards as R
from usvnav.envs.core import BatchedCore, StepBatch
from usvnav.envs.kinematics import advance, wrap_angle
from usvnav.maps.generate import SAFETY_MARGIN_PX, check_scenario
from usvnav.maps.geometry import CollisionRaster, segment_hits_box, start_pool
from usvnav.maps.grid import OccupancyGrid, Scenario
from usvnav.validate import MAX_EPISODE_STEPS, MAX_STEP_PX, positive_int, step_length

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

SINGLE_ACTIONS_DEG = np.arange(-60, 61, 10, dtype=np.float64)
"""The 13 heading changes of eq. (7): index 0 = -60 deg (starboard, clockwise), 6 = straight on, 12 = +60 deg."""
SINGLE_ACTIONS_RAD = np.deg2rad(SINGLE_ACTIONS_DEG)
OBS_DIM = 3


@dataclass(frozen=True)
class SingleUSVConfig:
    """Everything that defines a single-USV task besides the map."""

    kind: ClassVar[str] = "single"
    uses_map: ClassVar[bool] = True
    max_turn_deg: ClassVar[float] = 60.0
    """The largest heading change in one step (deg)."""

    speed: float = 50.0
    """Surge speed v in px per step (the paper uses 30 and 50; 50 is Fig. 10(d), the default scenario)."""
    max_steps: int = 150
    """Episode truncation length in steps."""
    rewards: R.SingleRewardConfig = field(default_factory=R.SingleRewardConfig)
    """Reward coefficients."""
    safety_half: int = 10
    """Half-size of the safety square in px (10 = the paper's 21 x 21 px square)."""
    random_start: bool = False
    """Start each episode at a random safe water cell with a random heading instead of the scenario start."""
    random_start_share: float = 1.0
    """With ``random_start``, the share of episodes that start at random; the others start at the scenario start."""

    @property
    def obs_dim(self) -> int:
        return OBS_DIM

    def __post_init__(self) -> None:
        step_length("speed", self.speed)
        positive_int("max_steps", self.max_steps, maximum=MAX_EPISODE_STEPS)
        positive_int("safety_half", self.safety_half, minimum=0, maximum=MAX_STEP_PX)
        share = self.random_start_share
        if isinstance(share, bool) or not isinstance(share, int | float) or not 0.0 <= share <= 1.0:
            raise ValueError(f"random_start_share must be a number in [0, 1], got {share!r}")


class SingleUSVCore(BatchedCore):
    """N single-USV episodes on one map, stepped together.

    State is a struct of arrays (``x``, ``y``, ``phi``, ``steps``); ``step`` takes N action indices. With
    ``autoreset=True`` an episode that ends is restarted in the same call (its final observation is returned in
    ``final_obs``). Randomness (random starts only) comes from the generator seeded in :meth:`reset`.
    """

    kind = "single"
    vessel_names = ("usv",)
    obs_dim = OBS_DIM
    n_actions = int(SINGLE_ACTIONS_DEG.size)
    action_dim = 1

    def __init__(
        self,
        grid: OccupancyGrid,
        num_envs: int = 1,
        config: SingleUSVConfig | None = None,
        scenario: Scenario | None = None,
        autoreset: bool = True,
    ) -> None:
        super().__init__(grid, num_envs, config or SingleUSVConfig(), scenario, autoreset)
        self.config: SingleUSVConfig
        check_scenario(grid, self.scenario)
        self.raster = CollisionRaster.build(grid, self.config.safety_half)
        self._scale = np.array([1.0 / grid.width, 1.0 / grid.height, 1.0 / math.pi])
        self.x = np.zeros(num_envs)
        self.y = np.zeros(num_envs)
        self.phi = np.zeros(num_envs)
        self._start_cells: NDArray[np.intp] | None = None

    # ---------------------------------------------------------------- resets
    def _random_start_cells(self) -> NDArray[np.intp]:
        if self._start_cells is None:
            sc = self.scenario
            pool, _ = start_pool(self.grid.occ, sc.start[:2], sc.goal, SAFETY_MARGIN_PX)
            self._start_cells = np.flatnonzero(pool)
        return self._start_cells

    def reset_envs(self, idx: NDArray[np.intp], start: tuple[float, float, float] | None = None) -> None:
        """Restart the episodes ``idx`` at ``start``, the scenario start, or random starts (config)."""
        n = idx.size
        if n == 0:
            return
        if start is not None:
            x, y, phi = (float(v) for v in start)
            check_scenario(self.grid, Scenario((x, y, phi), self.scenario.goal, self.scenario.goal_half))
            self.x[idx], self.y[idx], self.phi[idx] = x, y, wrap_angle(np.array(phi))
        elif self.config.random_start:
            rng = self._random(idx)
            cells = rng.choice(self._random_start_cells(), size=n)
            iy, ix = np.divmod(cells, self.grid.width)
            self.x[idx] = ix + rng.random(n)
            self.y[idx] = iy + rng.random(n)
            self.phi[idx] = rng.uniform(-math.pi, math.pi, n)
            if self.config.random_start_share < 1.0:  # the rest from the scenario start (no draw at share 1)
                at_start = idx[rng.random(n) >= self.config.random_start_share]
                self.x[at_start], self.y[at_start], self.phi[at_start] = self.scenario.start
        else:
            self.x[idx], self.y[idx], self.phi[idx] = self.scenario.start
        self.steps[idx] = 0

    def observation_bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        return np.array([0.0, 0.0, -1.0], np.float32), np.ones(OBS_DIM, np.float32)

    def observe(self) -> NDArray[np.float32]:
        """Normalised observations ``(x / W, y / H, phi / pi)``, shape (N, 3), clipped to the observation box."""
        return self._normalise(self.x, self.y, self.phi)

    def _normalise(self, x: FloatArray, y: FloatArray, phi: FloatArray) -> NDArray[np.float32]:
        obs = np.empty((x.size, OBS_DIM), np.float32)
        np.multiply(x, self._scale[0], out=obs[:, 0], casting="same_kind")
        np.multiply(y, self._scale[1], out=obs[:, 1], casting="same_kind")
        np.multiply(phi, self._scale[2], out=obs[:, 2], casting="same_kind")
        np.clip(obs[:, :2], 0.0, 1.0, out=obs[:, :2])  # off-map end states of collisions stay in the box
        return obs

    # ------------------------------------------------------------------ step
    def _entered_goal(self, x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray) -> BoolArray:
        """Segments that meet the goal square; only those ending near it need the slab test."""
        gx, gy = self.scenario.goal
        h = self.scenario.goal_half
        reach = h + self.config.speed + 1.0
        out = np.zeros(x0.shape, np.bool_)
        near = np.flatnonzero((np.abs(x1 - gx) <= reach) & (np.abs(y1 - gy) <= reach))
        if near.size:
            out[near] = segment_hits_box(x0[near], y0[near], x1[near], y1[near], gx, gy, h)
        return out

    def turn_limits_rad(self) -> FloatArray:
        return np.array([math.radians(self.config.max_turn_deg)])

    def step(self, actions: NDArray[np.integer]) -> StepBatch:
        """Advance all N vessels by one action each (indices into :data:`SINGLE_ACTIONS_DEG`)."""
        return self.step_turns(SINGLE_ACTIONS_RAD[self._check_actions(actions)])

    def step_turns(self, dphi: FloatArray, masks: bool = True) -> StepBatch:
        cfg = self.config
        rc = cfg.rewards
        gx, gy = self.scenario.goal
        x, y, phi = self.x, self.y, self.phi
        x1, y1, phi1 = advance(x, y, phi, dphi, cfg.speed)
        collision, unsafe = self.raster.move_checks(x, y, x1, y1)
        success = self._entered_goal(x, y, x1, y1) & ~collision
        phi_ref = np.arctan2(gy - y, gx - x) if rc.arrival_heading is None else np.full_like(x, rc.arrival_heading)
        terms = {
            "terminal": R.terminal_term(success, rc),
            "obstacle": R.obstacle_term(collision, rc.obstacle),
            "heading": R.heading_term(phi, phi + dphi, phi_ref, rc),
            "distance": R.distance_term(x1, y1, gx, gy, rc),
            "safety": R.safety_term(unsafe, rc.safety),
        }
        reward = terms["terminal"] + terms["obstacle"] + terms["heading"] + terms["distance"] + terms["safety"]
        self.x, self.y, self.phi = x1, y1, phi1
        return self._end_step(reward, success, collision, terms)
