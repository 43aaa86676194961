"""The batched three-USV formation MDP (paper III-C, SPEC 4): N formations x 3 vessels in arrays.

Vessel 0 is the leader, 1 follower 1, 2 follower 2; one centralised controller picks a joint action. The physics
(kinematics and the exact segment test) is the single-USV one, applied to all 3N vessels in one call.

Joint actions: ``Discrete(27)``, index ``9 * a_leader + 3 * a_follower1 + a_follower2`` with each ``a`` in
``{0: -10 deg, 1: 0 deg, 2: +10 deg}``. Index 0 turns all three clockwise (to starboard) and index 26 all three
anticlockwise: the paper's Table 3 numbers them from 1, so its "1" is our 0 and its "27" our 26; 13 = all
straight on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.kinematics import advance, wrap_angle
from usvnav.envs.single import BatchedCore, StepBatch
from usvnav.maps.generate import check_scenario
from usvnav.maps.geometry import CollisionRaster, segment_hits_box
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

VESSEL_NAMES = ("leader", "follower_1", "follower_2")
VESSEL_ACTIONS_DEG = np.array([-10.0, 0.0, 10.0])
"""Per-vessel heading changes; a vessel's action index is 0, 1 or 2."""
N_JOINT = 27
JOINT_TABLE = np.array([[i // 9, (i // 3) % 3, i % 3] for i in range(N_JOINT)], np.int64)
"""``JOINT_TABLE[j]`` = the three per-vessel action indices of joint action ``j``."""
FORMATION_OBS_DIM = 9
PAIRS = ((0, 1), (0, 2), (1, 2))
"""The pairs of the formation-distance term: (leader, f1) -> D1, (leader, f2) -> D2, (f1, f2) -> D3."""
TERM_NAMES = ("terminal", "obstacle", "distance", "formation_distance", "formation_position", "action")


def joint_action(a_leader: NDArray[np.integer], a_f1: NDArray[np.integer], a_f2: NDArray[np.integer]) -> NDArray:
    """Joint action index of three per-vessel indices (each 0, 1, 2)."""
    return 9 * np.asarray(a_leader) + 3 * np.asarray(a_f1) + np.asarray(a_f2)


@dataclass(frozen=True)
class FormationRewardConfig:
    """Coefficients of the formation reward (paper eqs. 13-17).

    Defaults respect both of the paper's orderings on a 500 x 500 px map, where the leader's L1 distance penalty
    is at most ``l_dist * (W + H) = 0.2``: fixed shape ``|obstacle| > |action| > |formation_distance| >
    |formation_position| > |distance|`` (eq. 16) and flexible shape without the action term (eq. 17). The
    obstacle penalty (20 per vessel) exceeds the discounted sum of the shape penalties a formation meets in
    practice (one or two broken pairs or rules per step: 0.6-1.2, 6-12 over the ``1 / (1 - 0.9)`` horizon); at
    their theoretical worst (every pair and rule broken, 2.5 per step) it does not. A penalty of 30, which would
    cover that worst case, trained markedly worse (fixed shape on the 1- and 3-obstacle maps unsolved after
    200,000 episodes, against 40,000-70,000 with 20).
    """

    terminal: float = 20.0
    """r_terminal when the leader enters the goal area."""
    obstacle: float = -20.0
    """r_obstacle per colliding vessel and per pair closer than the minimum separation (stacked)."""
    l_dist: float = 2e-4
    """lambda_3distance (per px) of ``-lambda (|x0 - xg| + |y0 - yg|)`` (eq. 13, leader only)."""
    formation_distance: float = -0.35
    """r_fd per pair whose distance is outside its allowed range (eq. 14)."""
    formation_position: float = -0.25
    """r_fp per broken relative-position rule (eq. 15)."""
    action: float = -0.5
    """r_action when the three next headings are not all equal (fixed mode only)."""

    def __post_init__(self) -> None:
        for name in ("terminal", "obstacle", "l_dist", "formation_distance", "formation_position", "action"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"formation reward {name} must be finite")
        if self.terminal <= 0 or self.obstacle >= 0:
            raise ValueError("formation rewards need terminal > 0 and obstacle < 0")
        if min(-self.formation_distance, -self.formation_position, -self.action, self.l_dist) < 0:
            raise ValueError("formation penalties must be <= 0 and l_dist >= 0")


@dataclass(frozen=True)
class FormationConfig:
    """Everything that defines a formation task besides the map."""

    mode: str = "flexible"
    """"fixed" (all six terms; keep the triangle) or "flexible" (no action term; the shape may vary)."""
    speed: float = 30.0
    """Surge speed of every vessel in px per step (the paper's 50 makes the 10 deg/step turns too wide for its
    maps; see ``usvnav.scenarios.FORMATION_SPEED``)."""
    max_steps: int = 150
    """Episode truncation length in steps."""
    rewards: FormationRewardConfig = field(default_factory=FormationRewardConfig)
    ranges: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = (
        (20.0, 45.0),
        (20.0, 45.0),
        (30.0, 65.0),
    )
    """Allowed distance ranges (px) D1 (leader-f1), D2 (leader-f2), D3 (f1-f2); D1 = D2 < D3 as in the paper."""
    offsets: tuple[tuple[float, float], tuple[float, float]] = ((-30.0, -10.0), (-10.0, 30.0))
    """Start positions of follower 1 and follower 2 relative to the leader (px, world frame)."""
    min_separation: float = 8.0
    """Vessels closer than this (px) after a step count as a collision."""
    position_rules: tuple[str, ...] = ("f2_above_leader", "f2_above_f1", "leader_right_of_f1")
    """Relative-position rules of eq. (15) as SPEC 4 resolves them; any subset of :data:`POSITION_RULES`."""
    random_start: bool = False
    """Start each episode with the leader at a random safe water cell (the triangle and heading kept)."""

    def __post_init__(self) -> None:
        if self.mode not in ("fixed", "flexible"):
            raise ValueError(f"mode must be 'fixed' or 'flexible', got {self.mode!r}")
        if isinstance(self.speed, bool) or not (math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"speed must be a positive number of px per step, got {self.speed}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {self.max_steps}")
        for name, (lo, hi) in zip(("D1", "D2", "D3"), self.ranges):
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
                raise ValueError(f"formation range {name} must be 0 <= min < max, got ({lo}, {hi})")
        if not (math.isfinite(self.min_separation) and self.min_separation >= 0):
            raise ValueError(f"min_separation must be >= 0, got {self.min_separation}")
        unknown = set(self.position_rules) - set(POSITION_RULES)
        if unknown:
            raise ValueError(f"unknown position rule(s) {sorted(unknown)}; known: {list(POSITION_RULES)}")


POSITION_RULES = ("f2_above_leader", "f2_above_f1", "leader_right_of_f1")
"""SPEC 4 / eq. (15): follower 2 has greater y than the leader and than follower 1; the leader has greater x than
follower 1 (the paper prints the three cases with inconsistent indices; SPEC 4 fixes this set)."""


def broken_rules(x: FloatArray, y: FloatArray, rules: tuple[str, ...]) -> NDArray[np.int64]:
    """Number of broken position rules per formation; ``x``, ``y`` have shape (N, 3)."""
    checks = {
        "f2_above_leader": y[:, 2] <= y[:, 0],
        "f2_above_f1": y[:, 2] <= y[:, 1],
        "leader_right_of_f1": x[:, 0] <= x[:, 1],
    }
    out = np.zeros(x.shape[0], np.int64)
    for r in rules:
        out += checks[r]
    return out


def pair_distances(x: FloatArray, y: FloatArray) -> FloatArray:
    """(N, 3) distances d(leader, f1), d(leader, f2), d(f1, f2)."""
    return np.stack([np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j]) for i, j in PAIRS], axis=1)


class FormationCore(BatchedCore):
    """N formations of three vessels on one map, stepped together (struct of arrays of shape (N, 3))."""

    vessel_names = VESSEL_NAMES
    obs_dim = FORMATION_OBS_DIM
    n_actions = N_JOINT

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
        self.x = np.zeros((num_envs, 3))
        self.y = np.zeros((num_envs, 3))
        self.phi = np.zeros((num_envs, 3))
        self._start_cells: NDArray[np.intp] | None = None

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
        if broken_rules(x[None], y[None], self.config.position_rules)[0]:
            raise ValueError(f"start triangle breaks the formation position rules {self.config.position_rules}")

    def _random_leader_starts(self, n: int) -> NDArray[np.float64]:
        if self._start_cells is None:
            from usvnav.maps.generate import SAFETY_MARGIN_PX
            from usvnav.maps.geometry import reachable_mask

            labels, navigable = reachable_mask(self.grid.occ, SAFETY_MARGIN_PX)
            gx, gy = self.scenario.goal
            label = labels[int(gy), int(gx)]
            pool = navigable & (labels == label)
            # Keep only leader cells whose followers also land on navigable water.
            iy, ix = np.nonzero(pool)
            ok = np.ones(iy.size, bool)
            for ox, oy in self.config.offsets:
                fx, fy = ix + int(round(ox)), iy + int(round(oy))
                inside = (fx >= 0) & (fx < self.grid.width) & (fy >= 0) & (fy < self.grid.height)
                ok &= inside
                ok[inside] &= pool[fy[inside], fx[inside]]
            self._start_cells = (iy * self.grid.width + ix)[ok]
        cells = self.rng.choice(self._start_cells, size=n)
        iy, ix = np.divmod(cells, self.grid.width)
        return np.stack([ix + 0.5, iy + 0.5], axis=1)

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
            leaders = self._random_leader_starts(idx.size)
            x, y, phi = self.triangle((0.0, 0.0, self.scenario.start[2]))
            self.x[idx] = leaders[:, :1] + x
            self.y[idx] = leaders[:, 1:] + y
            self.phi[idx] = phi
        else:
            x, y, phi = self.triangle(self.scenario.start)
            self.x[idx], self.y[idx], self.phi[idx] = x, y, phi
        self.steps[idx] = 0

    def observe(self) -> NDArray[np.float32]:
        """(N, 9): ``(x_i / W, y_i / H, phi_i / pi)`` for leader, follower 1, follower 2."""
        obs = np.empty((self.num_envs, 3, 3), np.float32)
        obs[:, :, 0] = np.clip(self.x / self.grid.width, 0.0, 1.0)
        obs[:, :, 1] = np.clip(self.y / self.grid.height, 0.0, 1.0)
        obs[:, :, 2] = self.phi / math.pi
        return obs.reshape(self.num_envs, FORMATION_OBS_DIM)

    # ------------------------------------------------------------------ step
    def step(self, actions: NDArray[np.integer]) -> StepBatch:
        """Advance all N formations by one joint action each (0..26)."""
        a = self._check_actions(actions)
        cfg = self.config
        rc = cfg.rewards
        gx, gy = self.scenario.goal
        dphi = np.deg2rad(VESSEL_ACTIONS_DEG[JOINT_TABLE[a]])  # (N, 3)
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
        out_of_range = (~self.pairs_in_range(d)).sum(axis=1)
        headings_differ = (np.abs(wrap_angle(phi1[:, 1:] - phi1[:, :1])) > 1e-9).any(axis=1)
        terms = {
            "terminal": np.where(success, rc.terminal, 0.0),
            "obstacle": rc.obstacle * n_collisions,
            "distance": -rc.l_dist * (np.abs(x1[:, 0] - gx) + np.abs(y1[:, 0] - gy)),
            "formation_distance": rc.formation_distance * out_of_range,
            "formation_position": rc.formation_position * broken_rules(x1, y1, cfg.position_rules),
            "action": np.where(headings_differ, rc.action, 0.0) if cfg.mode == "fixed" else np.zeros(len(a)),
        }
        reward = np.asarray(sum(terms.values()), np.float64)
        self.x, self.y, self.phi = x1, y1, phi1
        return self._end_step(reward, success, collision, terms)

    def pairs_in_range(self, d: FloatArray) -> BoolArray:
        """Which pair distances ``d`` (..., 3) lie inside their allowed ranges D1, D2, D3."""
        result: BoolArray = (d >= self._lo) & (d <= self._hi)
        return result
