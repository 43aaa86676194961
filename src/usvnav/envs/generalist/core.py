"""The batched goal-conditioned single-USV MDP of the generalist: many maps tiled in one atlas, a mission per
episode, the observation a vessel senses (its shield: :mod:`usvnav.envs.generalist.shield`)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.core import BatchedCore, StepBatch
from usvnav.envs.generalist.config import EVAL_MAP_SEED, EVAL_POOL_SEED, PROGRESS_CAP, GeneralistConfig, sensor_bearings
from usvnav.envs.generalist.shield import shield_moves
from usvnav.envs.single import SINGLE_ACTIONS_DEG, SINGLE_ACTIONS_RAD
from usvnav.maps.geometry import CollisionRaster, segment_hits_box
from usvnav.maps.grid import OccupancyGrid
from usvnav.maps.margin import MarginMap, ScaledRaster
from usvnav.maps.missions import Atlas, MissionPool, build_pool, tile_maps
from usvnav.maps.procedural import generated_map
from usvnav.sea.kinematics import advance, wrap_angle

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class GeneralistCore(BatchedCore):
    """N single-USV episodes spread over many maps, each with its own mission, stepped together.

    State per env: the map (``map_id``), the pool entry of its mission (``entry``: goal and geodesic field),
    the pose ``x, y, phi`` in its map's frame, the previous action and the geodesic distance to go.
    """

    kind = "generalist"
    raster: CollisionRaster | ScaledRaster  # type: ignore[assignment]  # a margin's raster answers the same queries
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
        keep_px: float = 0.0,
    ) -> None:
        """``keep_px``: a safety margin (px) from land the vessels treat as land itself (their range sensor, shield
        and collision test on :class:`usvnav.maps.margin.MarginMap`'s raster): what a planner keeping the margin
        sails on."""
        config = config or GeneralistConfig()
        self.atlas: Atlas = tile_maps(maps)
        super().__init__(self.atlas.grid, num_envs, config, None, autoreset)
        self.config: GeneralistConfig
        self.maps = maps
        lo, hi = config.mission_px
        self.pool = pool or build_pool(
            maps, config.goals_per_map, np.random.default_rng(pool_seed), config.goal_half, lo, hi
        )
        if keep_px > 0 and len(maps) == 1:  # one map's margin, shifted to where the atlas has the map
            self.raster = MarginMap.build(maps[0], keep_px).raster.shifted(*self.atlas.origins[0])
        elif keep_px > 0:
            self.raster = MarginMap.build(self.atlas.grid, keep_px).raster
        else:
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
        with np.errstate(invalid="ignore"):  # inf - inf where no water keeps a margin: masked just below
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
