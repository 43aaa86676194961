"""The batched single-USV MDP (paper III-B): resets, observations, the step through the paper's kinematics or
the vessel model, and its rewards."""

from __future__ import annotations

import copy
import math

import numpy as np
from numpy.typing import NDArray

from usvnav.envs import rewards as R
from usvnav.envs.core import BatchedCore, StepBatch
from usvnav.envs.single.config import (
    CHART_OBS_DIM,
    CHART_SCALE_PX,
    CURRENT_OBS_BOUND,
    OBS_DIM,
    SEA_OBS_DIM,
    SINGLE_ACTIONS_DEG,
    SINGLE_ACTIONS_RAD,
    SingleUSVConfig,
)
from usvnav.maps.generate import SAFETY_MARGIN_PX, check_scenario
from usvnav.maps.geodesic import cell_values, geodesic_lookup
from usvnav.maps.geometry import CollisionRaster, segment_hits_box, start_pool
from usvnav.maps.grid import OccupancyGrid, Scenario
from usvnav.sea.currents import M2_PERIOD_S, CurrentError, CurrentField, Uniform, parse_current, zermelo_uniform
from usvnav.sea.kinematics import advance, wrap_angle
from usvnav.sea.vessel import VESSELS, sail

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class SingleUSVCore(BatchedCore):
    """N single-USV episodes on one map, stepped together.

    State is a struct of arrays (``x``, ``y``, ``phi``, ``steps``); ``step`` takes N action indices. With
    ``autoreset=True`` an episode that ends is restarted in the same call (its final observation is returned in
    ``final_obs``). Randomness (random starts only) comes from the generator seeded in :meth:`reset`.
    """

    kind = "single"
    vessel_names = ("usv",)
    obs_dim = OBS_DIM
    current: CurrentField | None
    """The sea current (None: calm water)."""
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
        cfg = self.config
        self.vessel = VESSELS[cfg.vessel]
        self.current = parse_current(cfg.current, grid, cfg.wind)
        self.obs_dim = cfg.obs_dim
        self.step_s = self.vessel.step_s(cfg.speed, grid.metres_per_px)
        """Seconds of one step: the time to sail ``speed`` px through the water."""
        self.t = np.zeros(num_envs)
        """Each episode's time (s): the tidal clock."""
        self.r = np.zeros(num_envs)
        """Each vessel's yaw rate (rad/s; 0 for the paper's kinematics)."""
        self.current_mps = np.zeros((num_envs, 2))
        """The mean current (east, north m/s) each vessel met in its last step."""
        self.arrival_s = np.full(num_envs, np.nan)
        """When each vessel entered the goal area (s, at the end of the track segment that entered it; NaN
        before)."""
        self.last_track: tuple[FloatArray, FloatArray] | None = None
        """The ground track of the last step ((segments + 1, N) x and y px), when it went through the vessel
        model's integrator."""
        chart = cfg.observation == "chart"
        self._geodesic = geodesic_lookup(grid, self.scenario) if cfg.rewards.progress > 0 or chart else None
        """(H, W) geodesic px to the goal area of each cell (the ``progress`` term, the chart), or None."""
        self._downhill: FloatArray | None = None
        if chart:
            assert self._geodesic is not None
            gy, gx = np.gradient(self._geodesic.astype(np.float64))
            self._downhill = np.arctan2(-gy, -gx)
        if self.current is not None and self.current.stationary and self.current.max_speed() >= self.vessel.speed_mps:
            _check_reachable(self.current, self.vessel.speed_mps, self.scenario, grid)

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
        if self.config.sea:
            self.r[idx] = 0.0
            self.arrival_s[idx] = np.nan
            # a random tidal time for training's episodes; a given start (an evaluation, a mission) begins at 0
            random_time = self.config.random_time and start is None
            self.t[idx] = self._random(idx).uniform(0.0, M2_PERIOD_S, n) if random_time else 0.0

    def state_arrays(self) -> dict[str, NDArray[np.generic]]:
        arrays = super().state_arrays()
        if self.config.sea:  # the tidal clock and the yaw rate (absent from calm-water checkpoints)
            arrays.update(t=self.t, r=self.r)
        return arrays

    def observation_bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        lo, hi = [np.array([0.0, 0.0, -1.0], np.float32)], [np.ones(OBS_DIM, np.float32)]
        if self.current is not None:
            n = SEA_OBS_DIM * (1 + self.config.current_probes)
            lo.append(np.full(n, -CURRENT_OBS_BOUND, np.float32))
            hi.append(np.full(n, CURRENT_OBS_BOUND, np.float32))
        if self._downhill is not None:
            lo.append(np.array([-1.0, -1.0, 0.0], np.float32))
            hi.append(np.ones(CHART_OBS_DIM, np.float32))
        return np.concatenate(lo), np.concatenate(hi)

    def observe(self) -> NDArray[np.float32]:
        """Normalised observations ``(x / W, y / H, phi / pi)``, shape (N, 3), clipped to the observation box;
        with a current also the current along and across the heading over the vessel's speed, with the chart its
        three features (``observation``)."""
        obs = self._normalise(self.x, self.y, self.phi)
        parts = [obs]
        if self.current is not None:
            parts.append(self._current_features())
        if self._downhill is not None:
            rel = cell_values(self._downhill, self.x, self.y) - self.phi
            g = self._to_go(self.x, self.y)
            parts.append(np.stack([np.cos(rel), np.sin(rel), g / (g + CHART_SCALE_PX)], axis=-1).astype(np.float32))
        return obs if len(parts) == 1 else np.concatenate(parts, axis=1)

    def _current_features(self) -> NDArray[np.float32]:
        """(N, 2 (1 + K)): the current at each vessel and at its K probes (``current_probes``), each along and
        across the heading over the vessel's speed, clipped to the observation box."""
        k = self.config.current_probes
        bearing = self.phi[:, None] + 2.0 * math.pi / max(k, 1) * np.arange(k)  # (N, K)
        px = np.concatenate([self.x[:, None], self.x[:, None] + self.config.speed * np.cos(bearing)], axis=1)
        py = np.concatenate([self.y[:, None], self.y[:, None] + self.config.speed * np.sin(bearing)], axis=1)
        assert self.current is not None
        u, v = self.current.velocity(px, py, self.t[:, None])
        c, s = np.cos(self.phi)[:, None], np.sin(self.phi)[:, None]
        along = (u * c + v * s) / self.vessel.speed_mps  # the world frame: x east, y north, phi from +x
        across = (-u * s + v * c) / self.vessel.speed_mps
        out = np.stack([along, across], axis=-1).reshape(self.num_envs, -1)
        return np.clip(out, -CURRENT_OBS_BOUND, CURRENT_OBS_BOUND).astype(np.float32)

    def _normalise(self, x: FloatArray, y: FloatArray, phi: FloatArray) -> NDArray[np.float32]:
        obs = np.empty((x.size, OBS_DIM), np.float32)
        np.multiply(x, self._scale[0], out=obs[:, 0], casting="same_kind")
        np.multiply(y, self._scale[1], out=obs[:, 1], casting="same_kind")
        np.multiply(phi, self._scale[2], out=obs[:, 2], casting="same_kind")
        np.clip(obs[:, :2], 0.0, 1.0, out=obs[:, :2])  # off-map end states of collisions stay in the box
        return obs

    # ------------------------------------------------------------------ step
    def _entered_goal(
        self, x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray, longest: float | None = None
    ) -> BoolArray:
        """Segments that meet the goal square; only those ending near it need the slab test (``longest``: an
        upper bound of the segments' lengths, default the speed)."""
        gx, gy = self.scenario.goal
        h = self.scenario.goal_half
        reach = h + (self.config.speed if longest is None else longest) + 1.0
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
        if cfg.sea:
            x1, y1, phi1, collision, unsafe, entered = self._sail(dphi)
            success = entered & ~collision
        else:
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
        if self._geodesic is not None:
            terms["progress"] = rc.progress * (self._to_go(x, y) - self._to_go(x1, y1))
            reward = reward + terms["progress"]
        self.x, self.y, self.phi = x1, y1, phi1
        return self._end_step(reward, success, collision, terms)

    @property
    def to_go(self) -> FloatArray:
        """Geodesic px from each vessel to the goal area (a core with the chart or the progress term)."""
        if self._geodesic is None:
            raise ValueError("the geodesic distance to go needs observation='chart' or a progress reward")
        return self._to_go(self.x, self.y)

    @property
    def speed(self) -> float:
        """The step length (px)."""
        return float(self.config.speed)

    def branch(self, rows: NDArray[np.intp]) -> SingleUSVCore:
        """A core whose envs are copies of this one's envs ``rows`` (repeats allowed) in the same states, on the
        same map, current and tidal clock (no auto-reset): the lookahead of :func:`usvnav.training.rollout.greedy_paths`
        simulates ahead on it. Scoring reads :attr:`to_go`, so a lookahead needs the chart or the progress term."""
        sim = copy.copy(self)
        sim.num_envs, sim.autoreset, sim.rng, sim.env_rngs = int(rows.size), False, np.random.default_rng(0), None
        for name in ("x", "y", "phi", "steps", "t", "r", "arrival_s", "current_mps", "mask"):
            setattr(sim, name, getattr(self, name)[rows].copy())
        sim.final_mask, sim.last_track = sim.mask, None
        return sim

    def _to_go(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Geodesic px to the goal area from the cell under each point (the edge cells beyond the map)."""
        assert self._geodesic is not None
        return cell_values(self._geodesic, x, y)

    def _sail(self, dphi: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray, BoolArray, BoolArray]:
        """One step through :func:`usvnav.sea.vessel.sail`: the end poses, and collision (any ground-track
        segment blocked), unsafe (at the end point) and goal entered (by any segment)."""
        cfg = self.config
        track = sail(
            self.vessel, self.x, self.y, self.phi, self.r, self.phi + dphi, self.t, self.step_s,
            self.grid.metres_per_px, self.current, cfg.track_segments,
        )  # fmt: skip
        collision = np.zeros(self.num_envs, np.bool_)
        entered = np.zeros(self.num_envs, np.bool_)
        unsafe = collision
        n_seg = track.xs.shape[0] - 1
        for k in range(n_seg):
            x0, y0, x1, y1 = track.xs[k], track.ys[k], track.xs[k + 1], track.ys[k + 1]
            blocked, unsafe = self.raster.move_checks(x0, y0, x1, y1)
            longest = float((np.abs(x1 - x0) + np.abs(y1 - y0)).max(initial=0.0))
            now = ~entered & ~collision & self._entered_goal(x0, y0, x1, y1, longest)
            first = now & np.isnan(self.arrival_s)  # the first entry since the episode began
            self.arrival_s[first] = self.t[first] + (k + 1) * self.step_s / n_seg
            entered |= now
            collision |= blocked
        self.r = track.r
        self.t = self.t + self.step_s
        self.current_mps = np.stack([track.u_mean, track.v_mean], axis=-1)
        self.last_track = (track.xs, track.ys)
        return track.xs[-1], track.ys[-1], track.phi, collision, unsafe, entered


def _check_reachable(current: CurrentField, speed_mps: float, scenario: Scenario, grid: OccupancyGrid) -> None:
    """A uniform current at least the vessel's speed that sets away from the goal makes it unreachable (no heading
    of :func:`usvnav.sea.currents.zermelo_uniform` makes way along the line to it): refuse it in one line (other
    fields are judged by the rollout: an episode that cannot arrive is truncated)."""
    if not isinstance(current, Uniform):
        return
    u, v = current.velocity(np.zeros(1), np.zeros(1))
    bx, by = scenario.goal[0] - scenario.start[0], scenario.goal[1] - scenario.start[1]
    if math.isinf(zermelo_uniform(bx, by, float(u[0]), float(v[0]), speed_mps)[0]):
        raise CurrentError(
            f"map {grid.name!r}: the current {current.spec!r} ({current.max_speed():g} m/s) is at least the "
            f"vessel's speed ({speed_mps:g} m/s) and sets away from the goal: the goal cannot be reached"
        )
