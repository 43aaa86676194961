"""The goal-conditioned single-USV MDP of the generalist planner: one policy for any map and any mission.

The paper's state is the vessel's own pose on one map, so a trained policy is one memorised route. Here the
observation is what a vessel senses and knows of its mission, in its own frame, with no absolute position:

- ``n_rays`` ranges: the exact range to land
  (:meth:`usvnav.maps.geometry.CollisionRaster.exact_ray_fans`) over a full fan of bearings relative to the
  heading, dead ahead first, divided by ``sensor_range`` (0..1);
- the goal: ``cos``, ``sin`` of its bearing relative to the heading and ``d / (d + sensor_range)`` of its
  distance;
- the previous heading change / 60 deg, and the speed / ``sensor_range``;
- with ``chart=True`` the chart too: ``cos``, ``sin`` of the fast-marching geodesic's descent relative to the
  heading and ``g / (g + sensor_range)`` of the geodesic distance to go.

Vessels on many maps step in one array call: the maps are tiled into one :class:`usvnav.maps.missions.Atlas`
with land between them, so the exact segment test and the rays of one raster serve every map. Each episode
draws a mission from a :class:`usvnav.maps.missions.MissionPool` (a goal with its geodesic field and a start
connected to it through navigable water). The actions and kinematics are the paper's single USV (13 heading
changes of -60..+60 deg, constant speed; :func:`usvnav.sea.kinematics.advance`).

Rewards: ``terminal`` on entering the goal area, ``collision`` on touching land or leaving the map (both end
the episode), ``progress`` per step length gained on the geodesic distance to go (potential-based shaping,
capped at +-2 step lengths), and ``step_cost`` every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.core import BatchedCore, StepBatch
from usvnav.envs.single import SINGLE_ACTIONS_DEG, SINGLE_ACTIONS_RAD
from usvnav.maps.geometry import CollisionRaster, segment_hits_box
from usvnav.maps.grid import OccupancyGrid
from usvnav.maps.missions import Atlas, MissionPool, build_pool, tile_maps
from usvnav.maps.procedural import generated_map
from usvnav.sea.kinematics import advance, wrap_angle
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
    ``map_seed`` .. ``map_seed + ria_maps - 1`` of the ``ria`` family. 48 measured on one seed: the harbours and
    Falmouth's creeks as without, the generated and paper suites a little higher (docs/measurements/generalist.md)."""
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


def sailable(
    raster: CollisionRaster, x: FloatArray, y: FloatArray, phi: FloatArray, speed: FloatArray, depth: int
) -> NDArray[np.bool_]:
    """(M,) whether some sequence of ``depth`` moves (the 13 heading changes, ``speed`` px each) from each pose
    stays clear of land (exact; see :meth:`CollisionRaster.sense`)."""
    _, keep, _ = raster.sense(x, y, phi, speed, np.empty(0), 0.0, SINGLE_ACTIONS_RAD, depth)
    return np.asarray(keep.any(axis=1), np.bool_)


def shield_moves(
    raster: CollisionRaster,
    x: FloatArray,
    y: FloatArray,
    phi: FloatArray,
    speed: FloatArray,
    depth: int,
    reach: FloatArray,
    keep: NDArray[np.bool_] | None,
    margin_keep: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """(M, 13) the shield's mask: the heading changes that start ``depth`` clear moves against grown land
    (``margin_keep``, where a vessel has any), else against the land itself (``keep``, both from
    :meth:`CollisionRaster.sense` at ``depth``; None: computed here for the vessels that need it), at the
    longest lookahead up to ``depth`` that leaves a vessel some move; where not even one move is clear, the
    moves reaching farthest (``reach``)."""
    none = np.empty(0)

    def plain(rows: NDArray[np.intp], d: int) -> tuple[NDArray[np.bool_], FloatArray]:
        return raster.sense(x[rows], y[rows], phi[rows], speed[rows], none, 0.0, SINGLE_ACTIONS_RAD, d)[1:]

    reach = reach.copy()
    if margin_keep is None:
        assert keep is not None
        allowed = keep.copy()
    else:
        allowed = margin_keep.copy()
        stuck = np.flatnonzero(~allowed.any(axis=1))
        if stuck.size:
            allowed[stuck], reach[stuck] = (keep[stuck], reach[stuck]) if keep is not None else plain(stuck, depth)
    for d in range(depth - 1, 0, -1):  # shorter lookaheads for the vessels still without a move
        stuck = np.flatnonzero(~allowed.any(axis=1))
        if stuck.size == 0:
            return allowed
        if d == 1:  # one move: clear iff its range exceeds the step (reach is capped above it)
            allowed[stuck] = reach[stuck] > speed[stuck, None]
        else:
            allowed[stuck], reach[stuck] = plain(stuck, d)
    blocked = ~allowed.any(axis=1)
    allowed[blocked] = reach[blocked] >= reach[blocked].max(axis=1, keepdims=True)
    return allowed


class GeneralistCore(BatchedCore):
    """N single-USV episodes spread over many maps, each with its own mission, stepped together.

    State per env: the map (``map_id``), the pool entry of its mission (``entry``: goal and geodesic field),
    the pose ``x, y, phi`` in its map's frame, the previous action and the geodesic distance to go.
    """

    kind = "generalist"
    vessel_names = ("usv",)
    n_actions = int(SINGLE_ACTIONS_DEG.size)
    needs_scenario = False

    def __init__(
        self,
        maps: list[OccupancyGrid],
        num_envs: int = 1,
        config: GeneralistConfig | None = None,
        autoreset: bool = True,
        pool_seed: int = 0,
        pool: MissionPool | None = None,
    ) -> None:
        config = config or GeneralistConfig()
        self.atlas: Atlas = tile_maps(maps)
        super().__init__(self.atlas.grid, num_envs, config, None, autoreset)
        self.config: GeneralistConfig
        self.maps = maps
        lo, hi = config.mission_px
        self.pool = pool or build_pool(
            maps, config.goals_per_map, np.random.default_rng(pool_seed), config.goal_half, lo, hi
        )
        self.raster = CollisionRaster.build(self.atlas.grid, 0)
        self.margin_raster = CollisionRaster.grown(self.atlas.grid, config.clearance) if config.clearance else None
        """Land grown by ``clearance`` px, for the shield's margin (None without one)."""
        self.obs_dim = config.obs_dim
        self._angles = sensor_bearings(config.n_rays, config.sensor_fan)
        if config.chart:
            gy, gx = np.gradient(np.where(np.isfinite(self.pool.fields), self.pool.fields, np.nan), axis=(1, 2))
            self._descent = np.nan_to_num(np.arctan2(-gy, -gx)).astype(np.float32)
        self.x, self.y, self.phi = np.zeros(num_envs), np.zeros(num_envs), np.zeros(num_envs)
        self.entry = np.zeros(num_envs, np.int64)
        self.prev_action = np.full(num_envs, 6, np.int64)
        self.to_go = np.zeros(num_envs)
        self.speed = np.full(num_envs, config.speed[0])
        """Surge speed (px per step) of each env's episode."""
        self.shielded = config.shield > 0
        self.final_mask = self.mask.copy()
        self._reach = np.zeros((num_envs, self.n_actions))
        """The range along each move's heading at the last sensed pose (see :meth:`_move_collides`)."""
        self._sensed = np.full((5, num_envs), np.nan)
        """The ``x, y, phi, speed, entry`` at which each env was last sensed."""

    @classmethod
    def from_config(
        cls,
        config: GeneralistConfig,
        grid: OccupancyGrid | None,
        num_envs: int,
        scenario: object = None,
        autoreset: bool = True,
        evaluation: bool = False,
    ) -> GeneralistCore:
        """The core of a training run on its generated maps, or (``evaluation``) on the held-out evaluation
        maps with a fixed mission pool; ``grid`` and ``scenario`` are not used (missions come from the pool)."""
        if evaluation:
            seeds = range(EVAL_MAP_SEED, EVAL_MAP_SEED + config.eval_maps)
            maps = [generated_map(seed, size=config.map_size) for seed in seeds]
            return cls(maps, num_envs, config, autoreset, pool_seed=EVAL_POOL_SEED)
        seeds = range(config.map_seed, config.map_seed + config.train_maps)
        maps = [generated_map(seed, size=config.map_size) for seed in seeds]
        rias = range(config.map_seed, config.map_seed + config.ria_maps)
        maps += [generated_map(seed, "ria", size=config.map_size) for seed in rias]
        return cls(maps, num_envs, config, autoreset)

    # ---------------------------------------------------------------- resets
    def reset_envs(self, idx: NDArray[np.intp], start: tuple[float, float, float] | None = None) -> None:
        """New missions for the envs ``idx`` from the pool (``start`` is not used: missions come with starts)."""
        self._draw_missions(idx)
        if self.shielded and idx.size:
            self.mask[idx] = self.clear_moves(idx)

    def _restart(self, idx: NDArray[np.intp]) -> NDArray[np.float32]:
        self._draw_missions(idx)
        obs, mask = self._sense(idx)
        if mask is not None:
            self.mask[idx] = mask
        return obs

    def _draw_missions(self, idx: NDArray[np.intp]) -> None:
        if idx.size == 0:
            return
        entry, xy = self.pool.sample(self.rng, idx.size)
        self.entry[idx] = entry
        self.x[idx], self.y[idx] = xy[:, 0], xy[:, 1]
        goal = self.pool.goals[entry]
        bearing = np.arctan2(goal[:, 1] - xy[:, 1], goal[:, 0] - xy[:, 0])
        self.phi[idx] = wrap_angle(bearing + self.rng.uniform(-math.pi / 2, math.pi / 2, idx.size))
        self.prev_action[idx] = 6
        self.to_go[idx] = self.pool.geodesic(entry, xy[:, 0], xy[:, 1])
        lo, hi = self.config.speed
        self.speed[idx] = self.rng.uniform(lo, hi, idx.size) if hi > lo else lo
        self.steps[idx] = 0

    def clear_moves(self, idx: NDArray[np.intp]) -> NDArray[np.bool_]:
        """(len(idx), 13) the heading changes the shield allows (see ``shield``)."""
        mask = self._sense(idx)[1]
        assert mask is not None
        return mask

    def _margin_keep(
        self, ax: FloatArray, ay: FloatArray, phi: FloatArray, speed: FloatArray
    ) -> NDArray[np.bool_] | None:
        if self.margin_raster is None:
            return None
        none, depth = np.empty(0), self.config.shield
        return self.margin_raster.sense(ax, ay, phi, speed, none, 0.0, SINGLE_ACTIONS_RAD, depth)[1]

    def _refresh_masks(self) -> None:
        if self.shielded:
            self.mask = self.clear_moves(np.arange(self.num_envs))

    def set_missions(self, entry: NDArray[np.int64], start: FloatArray, speed: FloatArray) -> None:
        """Put every env on a given mission: pool entries (N,), start poses (N, 3) ``(x, y, phi)``, speeds (N,)."""
        self.entry[:] = entry
        self.x, self.y, self.phi = (np.array(start[:, k], np.float64) for k in range(3))
        self.phi = wrap_angle(self.phi)
        self.speed = np.broadcast_to(np.asarray(speed, np.float64), (self.num_envs,)).copy()
        self.prev_action[:] = 6
        self.to_go = self.pool.geodesic(self.entry, self.x, self.y)
        self.steps[:] = 0
        self._refresh_masks()

    def branch(self, rows: NDArray[np.intp]) -> GeneralistCore:
        """A core whose envs are copies of this one's envs ``rows`` (repeats allowed), in the same states, on the
        same maps and missions (the atlas, rasters and pool are shared, not copied; no auto-reset): what a planner
        simulates ahead on without touching the episodes themselves."""
        per_env = ("x", "y", "phi", "entry", "prev_action", "to_go", "speed", "steps", "mask", "_reach")
        sim: GeneralistCore = self._branched(rows, per_env)
        sim._sensed = self._sensed[:, rows].copy()
        return sim

    def state_arrays(self) -> dict[str, NDArray[np.generic]]:
        extra = {"entry": self.entry, "prev_action": self.prev_action, "to_go": self.to_go, "speed": self.speed}
        return {**super().state_arrays(), **extra}

    # ------------------------------------------------------------ observation
    def _atlas_xy(self, x: FloatArray, y: FloatArray, entry: NDArray[np.int64]) -> tuple[FloatArray, FloatArray]:
        origin = self.atlas.origins[self.pool.map_index[entry]]
        return x + origin[:, 0], y + origin[:, 1]

    def observe(self) -> NDArray[np.float32]:
        return self.observe_rows(np.arange(self.num_envs))

    def observe_rows(self, idx: NDArray[np.intp]) -> NDArray[np.float32]:
        return self._sense(idx, shield=False)[0]

    def _sense(
        self, idx: NDArray[np.intp], shield: bool = True
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_] | None]:
        """The observations of the envs ``idx`` and (shielded) their masks, from one pass of the ray caster."""
        cfg = self.config
        x, y, phi, entry = self.x[idx], self.y[idx], self.phi[idx], self.entry[idx]
        ax, ay = self._atlas_xy(x, y, entry)
        r, speed, depth = cfg.sensor_range, self.speed[idx], cfg.shield if shield and self.shielded else 0
        # With a clearance the plain shield is the fallback of the few vessels without a margin move: its
        # lookahead is left to shield_moves, for those only.
        margin = self._margin_keep(ax, ay, phi, speed) if depth else None
        fused = 1 if margin is not None else depth
        rays, keep, reach = self.raster.sense(ax, ay, phi, speed, self._angles, r, SINGLE_ACTIONS_RAD, fused)
        mask = None
        if depth:
            plain = None if margin is not None else keep
            mask = shield_moves(self.raster, ax, ay, phi, speed, depth, reach, plain, margin)
        self._reach[idx] = reach
        for k, value in enumerate((x, y, phi, speed, entry)):
            self._sensed[k, idx] = value
        obs = np.empty((idx.size, self.obs_dim), np.float32)
        n = cfg.n_rays
        np.divide(rays, r, out=obs[:, :n], casting="same_kind")
        goal = self.pool.goals[entry]
        dx, dy = goal[:, 0] - x, goal[:, 1] - y
        d = np.hypot(dx, dy)
        rel = np.arctan2(dy, dx) - phi
        obs[:, n], obs[:, n + 1], obs[:, n + 2] = np.cos(rel), np.sin(rel), d / (d + r)
        obs[:, n + 3], obs[:, n + 4] = SINGLE_ACTIONS_DEG[self.prev_action[idx]] / 60.0, speed / r
        if cfg.chart:
            _, h, w = self.pool.fields.shape
            ix, iy = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
            cell = (entry * h + np.clip(iy, 0, h - 1, out=iy)) * w + np.clip(ix, 0, w - 1, out=ix)
            down = self._descent.reshape(-1).take(cell) - phi
            g = np.minimum(self.to_go[idx], 1e6)
            obs[:, n + 5], obs[:, n + 6], obs[:, n + 7] = np.cos(down), np.sin(down), g / (g + r)
        return obs, mask

    def observation_bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        lo = np.concatenate([np.zeros(self.config.n_rays), [-1.0, -1.0, 0.0, -1.0, 0.0]])
        if self.config.chart:
            lo = np.concatenate([lo, [-1.0, -1.0, 0.0]])
        hi = np.ones(self.obs_dim, np.float32)
        hi[self.config.n_rays + 4] = self.config.speed[1] / self.config.sensor_range
        return lo.astype(np.float32), hi

    # ------------------------------------------------------------------ step
    def _move_collides(self, a: NDArray[np.integer], x1: FloatArray, y1: FloatArray) -> NDArray[np.bool_]:
        """Whether each env's move (action ``a``, to ``(x1, y1)``) touches land. Where the pose is still the one
        last sensed, the ray along the move's heading already answered (a move is clear iff the range along it
        exceeds the step length, the segment test's semantics, tested); elsewhere the exact segment test."""
        x, y, entry = self.x, self.y, self.entry
        sensed = self._sensed
        fresh = (x == sensed[0]) & (y == sensed[1]) & (self.phi == sensed[2]) & (self.speed == sensed[3])
        fresh &= entry == sensed[4]
        collision = self._reach[np.arange(self.num_envs), a] <= self.speed
        stale = np.flatnonzero(~fresh)
        if stale.size:
            ax0, ay0 = self._atlas_xy(x[stale], y[stale], entry[stale])
            ax1, ay1 = self._atlas_xy(x1[stale], y1[stale], entry[stale])
            collision[stale] = self.raster.move_checks(ax0, ay0, ax1, ay1)[0]
        return collision

    def step(self, actions: NDArray[np.integer]) -> StepBatch:
        """Advance all N vessels by one heading change each (indices into the 13 actions)."""
        a = self._check_actions(actions)
        rc = self.config.rewards
        x, y, phi, entry = self.x, self.y, self.phi, self.entry
        x1, y1, phi1 = advance(x, y, phi, SINGLE_ACTIONS_RAD[a], self.speed)
        collision = self._move_collides(a, x1, y1)
        goal = self.pool.goals[entry]
        success = segment_hits_box(x, y, x1, y1, goal[:, 0], goal[:, 1], self.pool.goal_half) & ~collision
        to_go = self.pool.geodesic(entry, x1, y1)
        gain = np.where(collision | ~np.isfinite(to_go), 0.0, self.to_go - to_go) / self.speed
        terms = {
            "terminal": np.where(success, rc.terminal, 0.0),
            "collision": np.where(collision, rc.collision, 0.0),
            "progress": rc.progress * np.clip(np.nan_to_num(gain), -PROGRESS_CAP, PROGRESS_CAP),
            "step_cost": np.full(a.shape, rc.step_cost),
        }
        reward = terms["terminal"] + terms["collision"] + terms["progress"] + terms["step_cost"]
        self.x, self.y, self.phi = x1, y1, phi1
        self.to_go = np.where(np.isfinite(to_go), to_go, self.to_go)
        self.prev_action = a.astype(np.int64)
        final_obs, mask = self._sense(np.arange(self.num_envs))
        if mask is not None:
            self.final_mask = mask
            self.mask = mask.copy()  # rows of auto-reset envs are replaced in _restart
        return self._end_step(reward, success, collision, terms, final_obs)
