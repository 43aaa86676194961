"""The batched three-USV formation MDP (paper III-C): resets, observations, the step and its rewards, and how a
rollout is judged (its shield: :mod:`usvnav.envs.formation.shield`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.core import BatchedCore, StepBatch
from usvnav.envs.formation.config import (
    FORMATION_OBS_DIM,
    JOINT_TABLE,
    N_JOINT,
    PROGRESS_STEP_CAP,
    SENSOR_ANGLES_DEG,
    START_HEADING_SPREAD,
    VESSEL_ACTIONS_RAD,
    VESSEL_NAMES,
    FormationConfig,
)
from usvnav.envs.formation.shield import FormationShield
from usvnav.envs.shape import (
    in_narrows,
    land_between,
    pair_distances,
    range_error,
    reform_report,
)
from usvnav.envs.viability import ViabilityTable
from usvnav.maps.generate import SAFETY_MARGIN_PX, check_scenario
from usvnav.maps.geodesic import cell_values, geodesic_lookup
from usvnav.maps.geometry import CollisionRaster, segment_hits_box, start_pool
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario
from usvnav.sea.kinematics import advance, wrap_angle

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def broken_rules(
    x: FloatArray, y: FloatArray, rules: tuple[str, ...], leader_phi: FloatArray | None = None
) -> NDArray[np.int64]:
    """Number of broken position rules per formation; ``x``, ``y`` have shape (N, 3). With ``leader_phi`` (N,)
    the rules are read in each leader's frame: "above" is to port of its heading and "right" ahead (for a
    leader heading +x the same as in the map's frame)."""
    if leader_phi is None:
        up, right = y, x
    else:
        c, s = np.cos(leader_phi)[:, None], np.sin(leader_phi)[:, None]
        up, right = -s * x + c * y, c * x + s * y  # to port, ahead
    checks = {
        "f2_above_leader": up[:, 2] <= up[:, 0],
        "f2_above_f1": up[:, 2] <= up[:, 1],
        "leader_right_of_f1": right[:, 0] <= right[:, 1],
    }
    out = np.zeros(x.shape[0], np.int64)
    for r in rules:
        out += checks[r]
    return out


class FormationCore(FormationShield, BatchedCore):
    """N formations of three vessels on one map, stepped together (struct of arrays of shape (N, 3))."""

    kind = "formation"
    vessel_names = VESSEL_NAMES
    obs_dim = FORMATION_OBS_DIM
    n_actions = N_JOINT
    action_dim = 3

    def __init__(
        self,
        grid: OccupancyGrid,
        num_envs: int = 1,
        config: FormationConfig | None = None,
        scenario: Scenario | None = None,
        autoreset: bool = True,
    ) -> None:
        super().__init__(grid, num_envs, config or FormationConfig(), scenario, autoreset)
        self.config: FormationConfig
        self.raster = CollisionRaster.build(grid)
        self._lo = np.array([r[0] for r in self.config.ranges])
        self._hi = np.array([r[1] for r in self.config.ranges])
        self.check_start(self.scenario.start)
        tx, ty, _ = self.triangle((0.0, 0.0, 0.0))
        self._nominal = pair_distances(tx[None], ty[None])[0]
        """The start triangle's pair distances (px)."""
        self.x = np.zeros((num_envs, 3))
        self.y = np.zeros((num_envs, 3))
        self.phi = np.zeros((num_envs, 3))
        self._start_cells: NDArray[np.intp] | None = None
        self._geodesic: NDArray[np.float32] | None = None
        self._downhill: NDArray[np.float64] | None = None
        sensors = self.config.observation == "sensors"
        guided = sensors or self.config.observation == "relative"
        if self.config.rewards.progress > 0 or self.config.random_start or guided:
            self._geodesic = geodesic_lookup(grid, self.scenario)
            gy, gx = np.gradient(self._geodesic.astype(np.float64))
            self._downhill = np.arctan2(-gy, -gx)
        self.shielded = bool(self.config.shield)
        self._shield_raster = (
            CollisionRaster.grown(grid, self.config.shield_margin) if self.config.shield_margin else self.raster
        )
        """What the shield's lookahead tests moves against (land grown by ``shield_margin``)."""
        self.final_mask = self.mask.copy()
        self._viability: ViabilityTable | None = None
        self._turning: ViabilityTable | None = None
        if self.config.viability or self.config.progress_metric == "turning":
            table = ViabilityTable.build(
                grid,
                self.scenario,
                self.config.speed,
                self.config.viability,
                self.config.viability_cell,
                self.config.viability_robust,
            )
            self._viability = table if self.config.viability else None
            self._turning = table if self.config.progress_metric == "turning" else None
        self.obs_dim = self.config.obs_dim
        if sensors:
            self._sensor_angles = np.deg2rad(np.array(SENSOR_ANGLES_DEG))

    # ---------------------------------------------------------------- resets
    def triangle(self, leader: tuple[float, float, float]) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The three start poses (x, y, phi) for a leader pose; all headings equal."""
        lx, ly, phi = leader
        (ax, ay), (bx, by) = self.config.offsets
        return np.array([lx, lx + ax, lx + bx]), np.array([ly, ly + ay, ly + by]), np.full(3, wrap_angle(np.array(phi)))

    def check_start(self, leader: tuple[float, float, float]) -> None:
        """Every vessel on water, the goal reachable, and the start triangle obeying the formation rules."""
        x, y, phi = self.triangle(leader)
        for name, vx, vy in zip(VESSEL_NAMES, x, y):
            try:
                check_scenario(
                    self.grid,
                    Scenario((float(vx), float(vy), float(phi[0])), self.scenario.goal, self.scenario.goal_half),
                )
            except MapError as exc:
                raise MapError(f"{name}: {exc}") from None
        d = pair_distances(x[None], y[None])[0]
        bad = [
            f"D{k + 1}={d[k]:.1f} px not in [{self._lo[k]:g}, {self._hi[k]:g}]"
            for k in range(3)
            if not self._lo[k] <= d[k] <= self._hi[k]
        ]
        if bad:
            raise ValueError(f"start triangle breaks the formation ranges: {', '.join(bad)}")
        if broken_rules(x[None], y[None], self.config.position_rules, self._rule_frame(phi[None]))[0]:
            raise ValueError(f"start triangle breaks the formation position rules {self.config.position_rules}")

    def _random_leader_starts(self, idx: NDArray[np.intp]) -> NDArray[np.float64]:
        if self._start_cells is None:
            sc = self.scenario
            pool, _ = start_pool(self.grid.occ, sc.start[:2], sc.goal, SAFETY_MARGIN_PX)
            # Keep only leader cells whose followers also land on navigable water.
            iy, ix = np.nonzero(pool)
            ok = np.ones(iy.size, bool)
            for ox, oy in self.config.offsets:
                fx, fy = ix + int(round(ox)), iy + int(round(oy))
                inside = (fx >= 0) & (fx < self.grid.width) & (fy >= 0) & (fy < self.grid.height)
                ok &= inside
                ok[inside] &= pool[fy[inside], fx[inside]]
            self._start_cells = (iy * self.grid.width + ix)[ok]
        downhill, cells_pool, lattice = self._downhill, self._start_cells, self._viability
        assert downhill is not None

        def draw(envs: NDArray[np.intp]) -> NDArray[np.float64]:
            """Leader poses of the envs ``envs``: a pool cell's centre, heading down the geodesic +- the spread
            (with a viability lattice, rounded to its heading bins, which the 10 deg turns then never leave)."""
            rng, k = self._random(envs), envs.size
            iy, ix = np.divmod(rng.choice(cells_pool, size=k), self.grid.width)
            heading = downhill[iy, ix] + rng.uniform(-START_HEADING_SPREAD, START_HEADING_SPREAD, k)
            if lattice is not None:
                bin_width = math.radians(10.0)
                heading = lattice.offset + bin_width * np.round((heading - lattice.offset) / bin_width)
            return np.stack([ix + 0.5, iy + 0.5, wrap_angle(heading)], axis=1)

        out = draw(idx)
        if lattice is not None:  # redraw starts the coupled shield cannot keep (a few rounds; see shield_mask)
            (ox1, oy1), (ox2, oy2) = self.config.offsets
            for _ in range(8):
                lx, ly, lphi = out[:, 0], out[:, 1], out[:, 2]
                reachable, need = lattice.leader_needs(lx, ly, lphi)
                fx, fy = lx[:, None] + np.array([ox1, ox2]), ly[:, None] + np.array([oy1, oy2])
                afloat = lattice.survival(fx, fy, np.repeat(lphi[:, None], 2, axis=1))
                bad = np.flatnonzero(~reachable | (afloat < need[:, None]).any(axis=1))
                if bad.size == 0:
                    break
                out[bad] = draw(idx[bad])
        return out

    def reset_envs(self, idx: NDArray[np.intp], start: tuple[float, float, float] | None = None) -> None:
        """Restart the formations ``idx`` with the leader at ``start`` (default: the scenario start)."""
        if idx.size == 0:
            return
        if start is not None:
            start = (float(start[0]), float(start[1]), float(start[2]))
            self.check_start(start)
            x, y, phi = self.triangle(start)
            self.x[idx], self.y[idx], self.phi[idx] = x, y, phi
        elif self.config.random_start:
            leaders = self._random_leader_starts(idx)
            x, y, _ = self.triangle((0.0, 0.0, 0.0))
            self.x[idx] = leaders[:, :1] + x
            self.y[idx] = leaders[:, 1:2] + y
            self.phi[idx] = leaders[:, 2:]
            if self.config.random_start_share < 1.0:  # the rest from the scenario start (no draw at share 1)
                at_start = idx[self._random(idx).random(idx.size) >= self.config.random_start_share]
                self.x[at_start], self.y[at_start], self.phi[at_start] = self.triangle(self.scenario.start)
        else:
            x, y, phi = self.triangle(self.scenario.start)
            self.x[idx], self.y[idx], self.phi[idx] = x, y, phi
        self.steps[idx] = 0
        if self.shielded:
            self.mask[idx] = self.shield_mask(self.x[idx], self.y[idx], self.phi[idx])

    def branch(self, rows: NDArray[np.intp]) -> FormationCore:
        """A core whose envs are copies of this one's envs ``rows`` (repeats allowed), in the same states and masks
        (the map, rasters, lattice and fields are shared, not copied; no auto-reset): what a search simulates ahead
        on without touching the episodes themselves (:func:`usvnav.planners.formation_search.formation_search`)."""
        sim: FormationCore = self._branched(rows, ("x", "y", "phi", "steps", "mask"))
        return sim

    def _refresh_masks(self) -> None:
        if self.shielded:
            self.mask = self.shield_mask(self.x, self.y, self.phi)

    def in_shape_fraction(self, path: FloatArray) -> float:
        d = pair_distances(path[:, :, 0], path[:, :, 1])
        return float(self.pairs_in_range(d).all(axis=1).mean())

    def solves(self, success: bool, path: FloatArray) -> bool:
        """Arrival collision-free; a fixed shape must also keep its ranges on ``min_in_shape`` of the poses, a
        flexible one re-form as ``flexible_solve`` says."""
        cfg = self.config
        if not success:
            return False
        if cfg.mode == "fixed":
            return self.in_shape_fraction(path) >= cfg.min_in_shape
        if cfg.flexible_solve == "arrival":
            return True
        r = self.shape_report(path)
        outside = r["fraction_in_shape_outside_narrows"]
        enough = outside is None or outside >= cfg.min_in_shape_outside_narrows
        clear = cfg.solve_clearance_px == 0 or all(
            self.raster.path_clearance(path[:, k, :2]) >= cfg.solve_clearance_px for k in range(3)
        )
        return bool(r["re_formed"] and r["keeps_together"] and enough and clear)

    def shape_report(self, path: FloatArray) -> dict[str, Any]:
        """Deformations, their causes and re-forming along a rollout ``path`` (:func:`usvnav.envs.shape.reform_report`),
        with ``narrows`` (per pose) and ``passage_width_px``."""
        narrows, width = in_narrows(self.raster, path, float(self._hi[2]))
        report = reform_report(path, self._lo, self._hi, narrows, land_between(self.raster, path))
        return {**report, "narrows": narrows, "passage_width_px": width}

    def observe(self) -> NDArray[np.float32]:
        """(N, 9): ``(x_i / W, y_i / H, phi_i / pi)`` for leader, follower 1, follower 2."""
        obs = np.empty((self.num_envs, 3, 3), np.float32)
        obs[:, :, 0] = np.clip(self.x / self.grid.width, 0.0, 1.0)
        obs[:, :, 1] = np.clip(self.y / self.grid.height, 0.0, 1.0)
        obs[:, :, 2] = self.phi / math.pi
        paper = obs.reshape(self.num_envs, FORMATION_OBS_DIM)
        if self.obs_dim == FORMATION_OBS_DIM:
            return paper
        lx, ly = self.x[:, 0], self.y[:, 0]
        g = self.geodesic_px(lx, ly) / (self.grid.width + self.grid.height)
        assert self._downhill is not None
        rel = cell_values(self._downhill, lx, ly) - self.phi[:, 0]
        guide = np.stack([np.minimum(g, 1.0), np.cos(rel), np.sin(rel)], axis=1)
        if self.config.observation == "relative":
            return np.concatenate([paper, self._relative_features(), guide], axis=1, dtype=np.float32)
        r = self.config.sensor_range
        rays = self.raster.ray_ranges(
            self.x[:, :, None], self.y[:, :, None], self.phi[:, :, None] + self._sensor_angles, r
        )
        return np.concatenate([paper, (rays / r).reshape(self.num_envs, -1), guide], axis=1, dtype=np.float32)

    def _relative_features(self) -> FloatArray:
        """(N, 9): the followers in the leader's frame / D3 max, their heading offsets / 60 deg (clipped to +-1),
        the pairs' signed range errors / their maxima (``observation="relative"``)."""
        scale = float(self._hi[2])
        c, s = np.cos(self.phi[:, :1]), np.sin(self.phi[:, :1])
        dx, dy = self.x[:, 1:] - self.x[:, :1], self.y[:, 1:] - self.y[:, :1]
        ahead, port = (c * dx + s * dy) / scale, (c * dy - s * dx) / scale
        turn = np.clip(wrap_angle(self.phi[:, 1:] - self.phi[:, :1]) / math.radians(60.0), -1.0, 1.0)
        d = pair_distances(self.x, self.y)
        error = range_error(d, self._lo, self._hi) / self._hi
        return np.concatenate([ahead, port, turn, error], axis=1)

    def observation_bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Lower and upper bounds of every observation feature."""
        lo = np.tile(np.array([0.0, 0.0, -1.0], np.float32), 3)
        hi = np.ones(FORMATION_OBS_DIM, np.float32)
        if self.obs_dim == FORMATION_OBS_DIM:
            return lo, hi
        if self.config.observation == "relative":  # positions and errors are unbounded in principle
            lo = np.concatenate([lo, np.full(4, -np.inf), [-1.0, -1.0], np.full(3, -1.0), [0.0, -1.0, -1.0]])
            hi = np.concatenate([hi, np.full(4, np.inf), [1.0, 1.0], np.full(3, np.inf), [1.0, 1.0, 1.0]])
            return lo.astype(np.float32), hi.astype(np.float32)
        n = 3 * len(SENSOR_ANGLES_DEG)
        lo = np.concatenate([lo, np.zeros(n + 1, np.float32), [-1.0, -1.0]]).astype(np.float32)
        return lo, np.ones(self.obs_dim, np.float32)

    # ------------------------------------------------------------------ step
    def turn_limits_rad(self) -> FloatArray:
        return np.full(3, math.radians(self.config.max_turn_deg))

    def step(self, actions: NDArray[np.integer]) -> StepBatch:
        """Advance all N formations by one joint action each (0..26)."""
        return self.step_turns(VESSEL_ACTIONS_RAD[JOINT_TABLE[self._check_actions(actions)]])

    def step_turns(self, dphi: FloatArray, masks: bool = True) -> StepBatch:
        """Advance all N formations by each vessel's heading change ``dphi`` (N, 3) (rad), as given (a continuous
        learner's turns pass the shield in :meth:`step_continuous`)."""
        cfg = self.config
        rc = cfg.rewards
        gx, gy = self.scenario.goal
        x, y, phi = self.x, self.y, self.phi
        x1, y1, phi1 = advance(x, y, phi, dphi, cfg.speed)
        hit, _ = self.raster.move_checks(x.ravel(), y.ravel(), x1.ravel(), y1.ravel())
        hit = hit.reshape(-1, 3)
        d = pair_distances(x1, y1)
        too_close = d < cfg.min_separation
        n_collisions = hit.sum(axis=1) + too_close.sum(axis=1)
        collision = n_collisions > 0
        success = segment_hits_box(x[:, 0], y[:, 0], x1[:, 0], y1[:, 0], gx, gy, self.scenario.goal_half)
        success &= ~collision
        in_range = self.pairs_in_range(d)
        out_of_range = (~in_range).sum(axis=1)
        headings_differ = (np.abs(wrap_angle(phi1[:, 1:] - phi1[:, :1])) > 1e-9).any(axis=1)
        narrows_factor = self._narrows_factor(x1, y1, phi1)
        terms = {
            "terminal": np.where(success, rc.terminal, 0.0),
            "obstacle": rc.obstacle * n_collisions,
            "distance": -rc.l_dist * (np.abs(x1[:, 0] - gx) + np.abs(y1[:, 0] - gy)),
            "formation_distance": rc.formation_distance * out_of_range,
            "formation_position": rc.formation_position
            * broken_rules(x1, y1, cfg.position_rules, self._rule_frame(phi1)),
            "shape_error": self._shape_term(rc.shape_error, range_error(d, self._lo, self._hi), narrows_factor),
            "shape_nominal": self._shape_term(rc.shape_nominal, d - self._nominal, narrows_factor),
            "clearance": self._clearance_term(x1, y1),
            "arrival_in_shape": np.where(success & in_range.all(axis=1), rc.arrival_in_shape, 0.0),
            "action": np.where(headings_differ, rc.action if cfg.mode == "fixed" else rc.headings_apart, 0.0),
            "progress": self._progress(x[:, 0], y[:, 0], phi[:, 0], x1[:, 0], y1[:, 0], phi1[:, 0]),
        }
        reward = np.asarray(sum(terms.values()), np.float64)
        self.x, self.y, self.phi = x1, y1, phi1
        if self.shielded:
            self.final_mask = self.shield_mask(x1, y1, phi1) if masks else np.ones_like(self.mask)
            self.mask = self.final_mask.copy()  # rows of auto-reset envs are replaced in reset_envs
        return self._end_step(reward, success, collision, terms)

    def _rule_frame(self, phi: FloatArray) -> FloatArray | None:
        """The leaders' headings where the position rules are read in the leader's frame, else None (the map's)."""
        return phi[:, 0] if self.config.position_frame == "leader" else None

    def _shape_term(self, coefficient: float, error: FloatArray, factor: FloatArray | float = 1.0) -> FloatArray:
        """``coefficient`` times the summed pair errors (px, (N, 3)), each / its range's maximum, capped at 1, times
        ``factor`` (per env)."""
        if coefficient == 0:
            return np.zeros(error.shape[0])
        result: FloatArray = coefficient * factor * np.minimum(np.abs(error) / self._hi, 1.0).sum(axis=1)
        return result

    def _narrows_factor(self, x1: FloatArray, y1: FloatArray, phi1: FloatArray) -> FloatArray | float:
        """Per env the factor ``shape_in_narrows`` where the leader's new pose is in the narrows, else 1."""
        rc = self.config.rewards
        if rc.shape_in_narrows == 1.0 or (rc.shape_error == 0 and rc.shape_nominal == 0):
            return 1.0
        path = np.stack([x1, y1, phi1], axis=-1)  # (N, 3 vessels, 3)
        narrows, _ = in_narrows(self.raster, path, float(self._hi[2]))
        return np.where(narrows, rc.shape_in_narrows, 1.0)

    def _clearance_term(self, x1: FloatArray, y1: FloatArray) -> FloatArray:
        rc = self.config.rewards
        if rc.clearance == 0:
            return np.zeros(x1.shape[0])
        near = np.maximum(1.0 - self.raster.clearance(x1, y1) / rc.clearance_px, 0.0)
        result: FloatArray = rc.clearance * near.sum(axis=1)
        return result

    def geodesic_px(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Geodesic distance (px) from points to the goal area, read from the cell under each point (the field is
        marched on first use where no reward term or observation needed it)."""
        if self._geodesic is None:
            self._geodesic = geodesic_lookup(self.grid, self.scenario)
        return cell_values(self._geodesic, x, y)

    def _progress(
        self, x0: FloatArray, y0: FloatArray, phi0: FloatArray, x1: FloatArray, y1: FloatArray, phi1: FloatArray
    ) -> FloatArray:
        c = self.config.rewards.progress
        if c == 0:
            return np.zeros(x0.shape)
        if self._turning is not None:
            # Steps to go on the turning-limited lattice, one step = speed px; a step off the lattice's reach (into
            # land, or from an unreachable pose) counts at most as PROGRESS_STEP_CAP steps either way.
            gain = self._turning.steps_to_goal(x0, y0, phi0) - self._turning.steps_to_goal(x1, y1, phi1)
            steps: FloatArray = c * self.config.speed * np.clip(gain, -PROGRESS_STEP_CAP, PROGRESS_STEP_CAP)
            return steps
        result: FloatArray = c * (self.geodesic_px(x0, y0) - self.geodesic_px(x1, y1))
        return result

    @property
    def pair_ranges(self) -> tuple[FloatArray, FloatArray]:
        """(lower, upper) bounds of the pair distances D1, D2, D3 (px)."""
        return self._lo.copy(), self._hi.copy()

    def pairs_in_range(self, d: FloatArray) -> BoolArray:
        """Which pair distances ``d`` (..., 3) lie inside their allowed ranges D1, D2, D3."""
        result: BoolArray = (d >= self._lo) & (d <= self._hi)
        return result
