"""The batched three-USV formation MDP (paper III-C): N formations x 3 vessels in arrays
(docs/paper/index.md).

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
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.core import BatchedCore, StepBatch
from usvnav.envs.shape import (
    NARROWS_CAP,
    PAIRS,
    in_narrows,
    land_between,
    pair_distances,
    passage_width,
    range_error,
    reform_report,
)
from usvnav.envs.viability import ViabilityTable
from usvnav.maps.generate import SAFETY_MARGIN_PX, check_scenario
from usvnav.maps.geodesic import cell_values, geodesic_lookup
from usvnav.maps.geometry import CollisionRaster, segment_hits_box, start_pool
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario
from usvnav.sea.kinematics import advance, wrap_angle
from usvnav.validate import MAX_EPISODE_STEPS, check_literals, check_rewards, positive_int, step_length

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

VESSEL_NAMES = ("leader", "follower_1", "follower_2")
VESSEL_ACTIONS_DEG = np.array([-10.0, 0.0, 10.0])
"""Per-vessel heading changes; a vessel's action index is 0, 1 or 2."""
VESSEL_ACTIONS_RAD = np.deg2rad(VESSEL_ACTIONS_DEG)
N_JOINT = 27
JOINT_TABLE = np.array([[i // 9, (i // 3) % 3, i % 3] for i in range(N_JOINT)], np.int64)
"""``JOINT_TABLE[j]`` = the three per-vessel action indices of joint action ``j``."""
_CONTINUOUS_TABLE = np.vstack([JOINT_TABLE, [[3, 3, 3], [4, 4, 4]]])
"""The continuous shield's 29 candidate joint steps (``FormationCore.shield_turns``): the lattice's 27, then the
learner's own turns (candidate 3 of each vessel) and their mean for all three (candidate 4)."""
FORMATION_OBS_DIM = 9
SENSOR_ANGLES_DEG = (-90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0)
"""Bearings (relative to each vessel's heading) of the range sensor of ``observation="sensors"``."""
SENSOR_OBS_DIM = FORMATION_OBS_DIM + 3 * len(SENSOR_ANGLES_DEG) + 3
RELATIVE_OBS_DIM = FORMATION_OBS_DIM + 4 + 2 + 3 + 3
"""``observation="relative"``: the paper's 9, the followers in the leader's frame (4), their heading offsets (2), the
three pair-range errors (3) and the leader's chart guidance (3)."""
START_HEADING_SPREAD = math.radians(30.0)
"""Exploring starts head down the geodesic towards the goal, plus a uniform turn of at most this much."""
PROGRESS_STEP_CAP = 3.0
"""Largest gain or loss (in steps) the turning-aware progress term credits for one step."""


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
    their theoretical worst (every pair and rule broken, 2.5 per step) it does not; a penalty large enough for
    that worst case trained markedly worse (docs/measurements/formation.md).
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
    shape_error: float = 0.0
    """usvnav's addition, off in the paper's MDP: reward per step times the summed range error of the three pairs,
    each pair's distance outside its range as a fraction of the range's maximum (capped at 1 per pair): a graded
    formation term (as formation control and VMAS's formation tasks use) that says which way is back into shape,
    where eq. (14) only says in or out. Must be <= 0."""
    shape_nominal: float = 0.0
    """usvnav's addition, off in the paper's MDP: reward per step times the summed distance error of the three pairs
    to the start triangle's (nominal) distances, each as a fraction of its range's maximum (capped at 1 per
    pair): pulls the shape towards the middle of its ranges, not only back inside them. Must be <= 0."""
    headings_apart: float = 0.0
    """usvnav's addition, off in the paper's MDP: reward in the flexible mode when the three next headings are not
    all equal (the fixed mode's ``action`` term, as a cost): vessels that keep one heading translate the triangle
    exactly, so the shape deforms only where a vessel turns on its own. Must be <= 0."""
    shape_in_narrows: float = 1.0
    """Factor on the ``shape_error`` and ``shape_nominal`` terms where the leader is in the narrows (open water
    across its track narrower than D3 max, :func:`usvnav.envs.shape.in_narrows`: where the flexible shape may
    deform): 1 the same everywhere, 0 free to deform there, as the flexible solve rule judges it. In [0, 1]."""
    clearance: float = 0.0
    """usvnav's addition, off in the paper's MDP: reward per vessel per step times how deep its next position lies
    inside ``clearance_px`` of land (1 on land, 0 at ``clearance_px`` or further): the paper's safety-square term of
    the single USV (eq. 9's r_sur), graded, for each vessel of the formation. Must be <= 0."""
    clearance_px: float = 6.0
    """The clearance (px) below which the ``clearance`` term starts."""
    arrival_in_shape: float = 0.0
    """usvnav's addition, off in the paper's MDP: extra reward when the leader arrives with all three pairs in
    range (the flexible shape's arrival in formation). Must be >= 0."""
    progress: float = 0.0
    """usvnav's addition, off in the paper's MDP: reward per px the leader gains on the fast-marching geodesic
    distance to the goal area (``progress * (g(s) - g(s'))``, land and obstacles respected). The paper's L1 term
    is ~1e-3 per step against a terminal reward 20 discounted by 0.9 per step, so a route of 40+ steps around
    obstacles or through a harbour entrance gives the learner almost no signal; this term is the standard
    progress shaping of navigation RL. Keep ``progress * speed`` below ``|formation_position|`` so the shape
    terms still dominate (0.005 per px = 0.15 per 30 px step)."""

    def __post_init__(self) -> None:
        check_rewards(self, "formation reward")
        if self.terminal <= 0 or self.obstacle >= 0:
            raise ValueError("formation rewards need terminal > 0 and obstacle < 0")
        penalties = [self.formation_distance, self.formation_position, self.action, self.shape_error]
        penalties += [self.shape_nominal, self.clearance, self.headings_apart]
        if max(penalties) > 0 or min(self.l_dist, self.progress, self.arrival_in_shape) < 0:
            raise ValueError("formation penalties must be <= 0 and l_dist, progress, arrival_in_shape >= 0")
        if not (math.isfinite(self.clearance_px) and 0 < self.clearance_px <= 100):
            raise ValueError(f"clearance_px must be a number of px in (0, 100], got {self.clearance_px!r}")
        if not 0.0 <= self.shape_in_narrows <= 1.0:
            raise ValueError(f"shape_in_narrows must be in [0, 1], got {self.shape_in_narrows!r}")


@dataclass(frozen=True)
class FormationConfig:
    """Everything that defines a formation task besides the map."""

    kind: ClassVar[str] = "formation"
    uses_map: ClassVar[bool] = True
    max_turn_deg: ClassVar[float] = 10.0
    """The largest heading change of one vessel in one step (deg)."""

    mode: Literal["fixed", "flexible"] = "flexible"
    """"fixed" (all six terms; keep the triangle) or "flexible" (no action term; the shape may vary)."""
    speed: float = 30.0
    """Surge speed of every vessel in px per step (the paper's 50 makes the 10 deg/step turns too wide for its
    maps; see ``usvnav.experiments.scenarios.FORMATION_SPEED``)."""
    max_steps: int = 150
    """Episode truncation length in steps."""
    rewards: FormationRewardConfig = field(default_factory=FormationRewardConfig)
    """Reward coefficients."""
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
    """Relative-position rules of eq. (15) as docs/paper/formation.md resolves them; any subset of
    :data:`POSITION_RULES`."""
    position_frame: Literal["map", "leader"] = "map"
    """Where the position rules are read: "map" the paper's (y up and x right of the map), which hold the start
    triangle of a formation heading east but break it turned (heading south-east beyond -55 deg follower 2 falls
    below follower 1), so a formation that turns is pushed into a column; "leader" (usvnav's addition) the same
    rules in the leader's frame (port for up, ahead for right): the triangle keeps them at any heading."""
    observation: Literal["paper", "sensors", "relative"] = "paper"
    """"paper": the paper's 9 features (eq. 11). "sensors" (usvnav's addition): those 9, then per vessel the ranges of
    :data:`SENSOR_ANGLES_DEG` over ``sensor_range`` (0..1), then the leader's guidance: geodesic distance to the
    goal / (W + H) and the cos, sin of the bearing of the geodesic's descent relative to its heading (what a
    vessel knows from a chart and its own range sensor). "relative" (usvnav's addition): the 9, then each follower's
    position in the leader's frame / D3 max, each follower's heading minus the leader's / 60 deg (clipped to
    +-1), each pair's signed range error (distance minus the nearest point of its range, / its maximum) and the
    leader's guidance: the shape as the formation itself sees it."""
    sensor_range: float = 150.0
    """Range (px) of the range sensor; readings are divided by it."""
    shield: int = 0
    """usvnav's addition, off in the paper's MDP: a safety shield with this many steps of lookahead. The core
    then publishes ``mask`` (N, 27): joint actions after which every vessel still has a collision-free heading
    sequence of ``shield`` steps (each vessel on its own), the three next positions stay ``min_separation``
    apart, or the leader reaches the goal; acting and the TD target use only those (when none is, those safe
    for the most vessels). The MDP is unchanged; the shield removes the actions that lead into land for sure."""
    shape_shield: Literal["off", "ranges", "rigid"] = "off"
    """usvnav's addition, off in the paper's MDP: the shield also keeps the shape (with ``shield`` 0, no shield, it
    does nothing). "ranges": among the joint actions it allows, only those after which the summed range error of
    the three pairs (px outside D1, D2, D3) is at most ``max(least allowed, now - shape_reform_px)``: in shape the
    formation stays in shape unless no safe joint action does (then it deforms the least), out of shape it closes
    at least ``shape_reform_px`` a step where it can. "rigid": the same, and in shape the spread of the three
    headings never grows where some allowed joint action keeps it (equal headings: all three turn alike, which
    translates the triangle exactly), so the shape drifts towards no edge of its ranges. Separations the reward
    would have to undo are never sailed; the learner picks among the rest."""
    shape_shield_narrows: bool = False
    """With ``shape_shield``: keep the shape in the narrows too. False (default): where the leader is in the narrows
    (open water across its track narrower than D3 max, :func:`usvnav.envs.shape.in_narrows`, the solve rule's
    narrows) the shield lets the shape go, so the formation can shrink into a column where the triangle cannot
    pass; once out, the re-forming pace applies."""
    shape_reform_px: float = 5.0
    """With ``shape_shield``: the least decrease (px per step) of the summed range error the shield asks of a
    formation out of shape, where some allowed joint action achieves it."""
    shield_margin: int = 0
    """usvnav's addition: the shield's collision lookahead treats land grown by this many px as land (the real
    collision test is unchanged; with ``shield`` 0 it does nothing), so the formation keeps that clearance wherever
    the shield has a choice (Fig. 14(b)'s larger safety margin)."""
    progress_metric: Literal["geodesic", "turning"] = "geodesic"
    """Distance-to-go of the ``progress`` reward term: "geodesic" (fast marching through water, px) or "turning"
    (fewest steps on the turning-limited pose lattice of :mod:`usvnav.envs.viability`, times ``speed``): the
    geodesic of a point vessel runs through gaps a 172 px turning radius cannot follow."""
    viability: int = 0
    """usvnav's addition, off in the paper's MDP: extend the shield with the turning-limited pose lattice of
    :mod:`usvnav.envs.viability` up to this horizon: the leader's next pose must keep the goal area reachable on
    the lattice, in T more steps, and each follower's must have clear water for min(T, viability) more steps (its
    episode lasts as long as the leader's). From a state that satisfies this some joint action keeps it (on the
    lattice), so a shielded policy is not led into a dead end. Exploring starts are then drawn among the states
    that satisfy it, with headings on the lattice's bins."""
    viability_cell: float = 3.0
    """Cell size (px) of the viability lattice; land is inflated by ``max(2, ceil(cell))`` px for it. A finer
    lattice builds slower and sits closer to the exact reach of a pose, the lattice being consistent at cell
    centres only (build times and their effect: docs/results/shield_random_policy.txt)."""
    viability_robust: bool = False
    """With ``viability``: each lattice state's successor is every cell a pose anywhere in its cell can reach (the
    worst of up to 2 x 2), not only the cell its centre reaches, so the shield's condition holds for real poses, not
    only cell centres: from a pose that meets it some joint action keeps it. Off (the default): centres only, which
    in narrow water lets a pose the table rated 25 steps afloat reach one with no clear step (a shielded random
    policy on the dense map arrives far more often with it: docs/results/shield_invariant.md). More conservative: at
    ``viability_cell`` 3 it closes the Portsmouth entrance (1.5 keeps it open)."""
    random_start: bool = False
    """Exploring starts: each episode puts the leader on a random water cell 10 px clear of land and connected to
    the goal, the followers at their usual offsets (their cells also in that pool), all three heading down the
    geodesic towards the goal area +- 30 deg (evaluation always starts from the scenario start)."""
    random_start_share: float = 1.0
    """With ``random_start``, the share of episodes that start at random; the others start at the scenario start."""
    min_in_shape: float = 0.9
    """A fixed-shape rollout solves the task only with all pair distances in range on this fraction of its
    poses."""
    flexible_solve: Literal["reform", "arrival"] = "reform"
    """When a flexible-shape rollout solves the task. "reform": it arrives collision-free in shape, every
    deformation re-forms within :data:`usvnav.envs.shape.REFORM_STEPS` steps of its cause being behind, no pair is
    ever further apart than :data:`usvnav.envs.shape.MAX_SPREAD` x D3 max, and all pairs are in range on
    ``min_in_shape_outside_narrows`` of the poses outside the narrows (:mod:`usvnav.envs.shape`). "arrival": the
    leader arrives collision-free (usvnav 0.1's rule, which a formation that disbands meets)."""
    min_in_shape_outside_narrows: float = 0.8
    """The fraction of a flexible rollout's poses outside the narrows that must be in shape (rule "reform")."""
    solve_clearance_px: float = 0.0
    """A flexible rollout (rule "reform") solves the task only keeping every vessel at least this far (px) from land
    all along its path (Fig. 14(b)'s larger safety margin; 0: any collision-free path)."""

    @property
    def obs_dim(self) -> int:
        return {"sensors": SENSOR_OBS_DIM, "relative": RELATIVE_OBS_DIM}.get(self.observation, FORMATION_OBS_DIM)

    def __post_init__(self) -> None:
        check_literals(self)
        step_length("speed", self.speed)
        positive_int("max_steps", self.max_steps, maximum=MAX_EPISODE_STEPS)
        for name, (lo, hi) in zip(("D1", "D2", "D3"), self.ranges):
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
                raise ValueError(f"formation range {name} must be 0 <= min < max, got ({lo}, {hi})")
        if not (math.isfinite(self.min_separation) and self.min_separation >= 0):
            raise ValueError(f"min_separation must be >= 0, got {self.min_separation}")
        if isinstance(self.shield, bool) or not isinstance(self.shield, int) or not 0 <= self.shield <= 6:
            raise ValueError(f"shield must be a lookahead of 0 to 6 steps, got {self.shield!r}")
        if isinstance(self.viability, bool) or not isinstance(self.viability, int) or not 0 <= self.viability <= 50:
            raise ValueError(f"viability must be a horizon of 0 to 50 steps, got {self.viability!r}")
        if isinstance(self.viability_cell, bool) or not (
            isinstance(self.viability_cell, int | float) and 0.5 <= self.viability_cell <= 10
        ):
            raise ValueError(f"viability_cell must be a lattice cell of 0.5 to 10 px, got {self.viability_cell!r}")
        if not (math.isfinite(self.shape_reform_px) and 0.0 <= self.shape_reform_px <= 100.0):
            raise ValueError(f"shape_reform_px must be a number of px in [0, 100], got {self.shape_reform_px!r}")
        if isinstance(self.shield_margin, bool) or not isinstance(self.shield_margin, int):
            raise ValueError(f"shield_margin must be a whole number of px, got {self.shield_margin!r}")
        if not 0 <= self.shield_margin <= 20:
            raise ValueError(f"shield_margin must be 0 to 20 px, got {self.shield_margin!r}")
        if self.viability and not self.shield:
            raise ValueError("viability extends the shield: set shield >= 1 too")
        if not (math.isfinite(self.solve_clearance_px) and 0.0 <= self.solve_clearance_px <= 100.0):
            raise ValueError(f"solve_clearance_px must be a number of px in [0, 100], got {self.solve_clearance_px!r}")
        for name in ("min_in_shape", "min_in_shape_outside_narrows", "random_start_share"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, int | float) and 0.0 <= value <= 1.0):
                raise ValueError(f"{name} must be in [0, 1], got {value!r}")
        if not (math.isfinite(self.sensor_range) and self.sensor_range > 0):
            raise ValueError(f"sensor_range must be a positive number of px, got {self.sensor_range}")
        unknown = set(self.position_rules) - set(POSITION_RULES)
        if unknown:
            raise ValueError(f"unknown position rule(s) {sorted(unknown)}; known: {list(POSITION_RULES)}")


POSITION_RULES = ("f2_above_leader", "f2_above_f1", "leader_right_of_f1")
"""Eq. (15) as docs/paper/formation.md resolves it: follower 2 has greater y than the leader and than follower 1;
the leader has greater x than follower 1 (the paper prints the three cases with inconsistent indices; this set is the
resolution). See ``FormationConfig.position_frame`` for the same rules in the leader's frame."""


def _heading_spread(phi: FloatArray) -> FloatArray:
    """The largest pairwise difference (rad, wrapped) of the three headings in the last axis of ``phi``."""
    d = [np.abs(wrap_angle(phi[..., i] - phi[..., j])) for i, j in PAIRS]
    result: FloatArray = np.maximum(np.maximum(d[0], d[1]), d[2])
    return result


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


class FormationCore(BatchedCore):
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

    def shield_mask(self, x: FloatArray, y: FloatArray, phi: FloatArray) -> BoolArray:
        """(n, 27) joint actions the shield allows from poses ``x, y, phi`` of shape (n, 3) (see ``shield``)."""
        first = np.broadcast_to(VESSEL_ACTIONS_RAD, (x.shape[0], 3, 3))
        return self._shield_columns(x, y, phi, first, JOINT_TABLE)

    def shield_turns(self, dphi: FloatArray) -> FloatArray:
        """The heading changes (N, 3) the shield lets a continuous learner make from the current poses: its own
        ``dphi`` (N, 3) where the shield's rules (``shield``, ``shape_shield``) allow them as they would allow a
        joint action; else the allowed one nearest to them among the same turn for all three (their mean: what a
        fixed formation keeps) and the 27 joint actions of the lattice. The rules never leave all of those out,
        so the nearest exists. The learner's own action is what it learns from (the shield is part of the
        environment to it). Without a shield, ``dphi``."""
        if not self.shielded:
            return dphi
        n = dphi.shape[0]
        common = np.broadcast_to(dphi.mean(axis=1)[:, None, None], (n, 3, 1))
        first = np.concatenate([np.broadcast_to(VESSEL_ACTIONS_RAD, (n, 3, 3)), dphi[:, :, None], common], axis=2)
        mask = self._shield_columns(self.x, self.y, self.phi, first, _CONTINUOUS_TABLE)
        joint = first[:, np.arange(3), _CONTINUOUS_TABLE]  # (n, 29, 3) each column's turns
        gap = np.where(mask, np.square(joint - dphi[:, None, :]).sum(axis=-1), np.inf)
        nearest = joint[np.arange(n), gap.argmin(axis=1)]
        result: FloatArray = np.where(mask[:, N_JOINT, None], dphi, nearest)
        return result

    def _shield_columns(
        self, x: FloatArray, y: FloatArray, phi: FloatArray, first: FloatArray, table: NDArray[np.intp]
    ) -> BoolArray:
        """(n, J) which of J joint first steps the shield allows from poses ``x, y, phi`` (n, 3): ``first`` (n, 3,
        k) holds each vessel's k candidate first turns (rad), ``table`` (J, 3) the candidate of each vessel in
        each joint step; steps after the first are the lattice's three turns.

        Each vessel's tree of heading sequences is grown one level at a time, so a prefix is tested once:
        k + 3k + 9k segments per vessel for a 3-step lookahead, and only for vessels with land within reach of
        the lookahead (``shield * speed``). A leader branch that enters the goal area is safe from there on (the
        episode ends).
        """
        cfg = self.config
        n, k = x.shape[0], first.shape[2]
        gx, gy, gh = self.scenario.goal[0], self.scenario.goal[1], self.scenario.goal_half
        vx, vy, vphi = x.ravel(), y.ravel(), phi.ravel()  # (3n,) vessel poses, leader first in each formation
        leader = np.arange(vx.size) % 3 == 0
        raster = self._shield_raster
        # First step for every vessel: next positions, clear or not, the leader into the goal or not.
        qx1, qy1, ph1 = advance(vx[:, None], vy[:, None], vphi[:, None], first.reshape(-1, k), cfg.speed)
        x0, y0 = np.repeat(vx, k), np.repeat(vy, k)
        hit1 = raster.move_checks(x0, y0, qx1.ravel(), qy1.ravel())[0].reshape(-1, k)
        goal1 = segment_hits_box(x0, y0, qx1.ravel(), qy1.ravel(), gx, gy, gh).reshape(-1, k) & leader[:, None]
        clear1 = ~hit1
        safe = clear1.copy()  # (3n, first action); deeper levels below for vessels near land
        near = np.flatnonzero(raster.clearance(vx, vy) <= cfg.shield * cfg.speed + 2.0)
        if cfg.shield > 1 and near.size:
            alive = self._lookahead_alive(qx1[near], qy1[near], ph1[near], clear1[near], goal1[near], leader[near])
            safe[near] = alive.reshape(near.size, k, -1).any(axis=-1)
        safe3, clear3 = safe.reshape(n, 3, k), clear1.reshape(n, 3, k)  # (n, vessel, first action)
        leader_goal = goal1.reshape(n, 3, k)[:, 0] & clear3[:, 0]  # (n, first action of the leader)
        vessels = np.arange(3)
        qx, qy = qx1.reshape(n, 3, k), qy1.reshape(n, 3, k)
        nx, ny = qx[:, vessels, table], qy[:, vessels, table]  # (n, J, 3) next positions
        apart = np.ones((n, len(table)), bool)
        for i, j in PAIRS:
            apart &= np.hypot(nx[..., i] - nx[..., j], ny[..., i] - ny[..., j]) >= cfg.min_separation
        joint_safe = safe3[:, vessels, table]  # (n, J, vessel)
        if self._viability is not None:
            self._keep_viable(joint_safe, qx, qy, ph1.reshape(n, 3, k), table)
        n_safe = joint_safe.sum(axis=-1) + 3 * apart  # (n, J): 6 = every vessel safe and apart
        finishes = leader_goal[:, table[:, 0]] & clear3[:, vessels, table].all(axis=-1) & apart
        # Where no joint action is safe for all three, keep those that are safe for the most vessels.
        mask: BoolArray = (n_safe == n_safe.max(axis=1, keepdims=True)) | finishes
        if cfg.shape_shield != "off":
            mask = self._shape_shielded(mask, x, y, phi, (nx, ny), first[:, vessels, table])
        return mask

    def _lookahead_alive(
        self, px: FloatArray, py: FloatArray, ph: FloatArray, alive: BoolArray, goal: BoolArray, leader: BoolArray
    ) -> BoolArray:
        """(m, k 3^(shield-1)) which branches of the vessels' heading trees stay clear for the shield's lookahead:
        from their first-step poses ``px, py, ph`` (m, k), ``alive`` those first steps clear, ``goal`` those that
        bring a leader (``leader`` (m,)) into the goal area, safe from there on."""
        cfg, raster = self.config, self._shield_raster
        gx, gy, gh = self.scenario.goal[0], self.scenario.goal[1], self.scenario.goal_half
        m = px.shape[0]
        done = goal & alive  # the leader has reached the goal on this branch
        near_leader = leader[:, None]
        for _ in range(cfg.shield - 1):
            sx, sy = np.repeat(px, 3, axis=-1), np.repeat(py, 3, axis=-1)
            px, py, ph = (
                v.reshape(m, -1)
                for v in advance(px[..., None], py[..., None], ph[..., None], VESSEL_ACTIONS_RAD, cfg.speed)
            )
            hit = raster.move_checks(sx.ravel(), sy.ravel(), px.ravel(), py.ravel())[0].reshape(px.shape)
            alive, done = np.repeat(alive, 3, axis=-1), np.repeat(done, 3, axis=-1)
            alive &= done | ~hit
            arrive = segment_hits_box(sx.ravel(), sy.ravel(), px.ravel(), py.ravel(), gx, gy, gh)
            done |= alive & arrive.reshape(px.shape) & near_leader
        return alive

    def _keep_viable(
        self, joint_safe: BoolArray, qx: FloatArray, qy: FloatArray, ph: FloatArray, table: NDArray[np.intp]
    ) -> None:
        """Clear, in ``joint_safe`` (n, J, vessel), the joint steps that leave the viability lattice's safe set: the
        leader must keep the goal area within reach of its turning radius, and each follower must have clear water
        for as long as the leader still needs (capped at the horizon), both on the lattice. From a state that
        satisfies this, a joint action that keeps it exists (on the lattice): the leader gains a step, each
        follower loses at most one. ``qx, qy, ph`` (n, vessel, first action): the first-step poses."""
        assert self._viability is not None
        reachable, need = self._viability.leader_needs(qx[:, 0], qy[:, 0], ph[:, 0])  # (n, leader action)
        afloat = self._viability.survival(qx[:, 1:], qy[:, 1:], ph[:, 1:])  # (n, follower, its action)
        joint_safe[..., 0] &= reachable[:, table[:, 0]]
        for f in (1, 2):
            joint_safe[..., f] &= afloat[:, f - 1, table[:, f]] >= need[:, table[:, 0]]

    def _shape_shielded(
        self, mask: BoolArray, x: FloatArray, y: FloatArray, phi: FloatArray, nxt: tuple[FloatArray, FloatArray],
        turns: FloatArray,
    ) -> BoolArray:  # fmt: skip
        """``mask`` (n, J) cut by the shape shield (``shape_shield``), from poses ``x, y, phi`` (n, 3), the next
        positions ``nxt`` ((n, J, 3) each) and turns ``turns`` (n, J, 3) of the J joint steps; where the leader is
        in the narrows (unless ``shape_shield_narrows``) the shape is let go."""
        cfg = self.config
        error = np.abs(range_error(pair_distances(x, y), self._lo, self._hi)).sum(axis=1)  # (n,) px now
        shaped = self._keep_shape(mask, error, *nxt)
        if cfg.shape_shield == "rigid":
            shaped = self._keep_headings(shaped, error == 0.0, phi, turns)
        if not cfg.shape_shield_narrows:
            # Port plus starboard is at least twice the clearance: only leaders closer than half of D3 max
            # to land (+1 px: the clearance lookup may overestimate by < 1 px) can be in the narrows.
            d3_max = float(self._hi[2])
            close = np.flatnonzero(self.raster.clearance(x[:, 0], y[:, 0]) < d3_max / 2 + 1.0)
            leader = x[close, 0], y[close, 0], phi[close, 0]
            width = passage_width(self.raster, *leader, NARROWS_CAP * d3_max, exact=True)
            narrows = close[width < d3_max]
            shaped[narrows] = mask[narrows]
        return shaped

    def _keep_shape(self, mask: BoolArray, error: FloatArray, nx: FloatArray, ny: FloatArray) -> BoolArray:
        """``mask`` (n, 27) cut to the joint actions that keep or regain the shape (``shape_shield``): summed range
        error after the action (``nx``, ``ny``: (n, 27, 3) next positions) at most ``max(least allowed, error -
        shape_reform_px)``, ``error`` (n,) the summed range error now. Never empty where ``mask`` is not."""
        after = np.abs(range_error(pair_distances(nx, ny), self._lo, self._hi)).sum(axis=-1)  # (n, 27)
        least = np.where(mask, after, np.inf).min(axis=1)
        bound = np.maximum(least, error - self.config.shape_reform_px)
        kept: BoolArray = mask & (after <= bound[:, None] + 1e-9)
        return kept

    def _keep_headings(self, mask: BoolArray, in_shape: BoolArray, phi: FloatArray, turns: FloatArray) -> BoolArray:
        """``mask`` (n, J) cut, for the formations ``in_shape``, to the joint actions (their turns: ``turns`` (n, J,
        3)) after which the spread of the three headings (largest pairwise difference) is no larger than now,
        where one is allowed (``shape_shield`` = "rigid"). Never empty where ``mask`` is not."""
        now = _heading_spread(phi)  # (n,)
        after = _heading_spread(phi[:, None, :] + turns)  # (n, J)
        keeps = mask & (after <= now[:, None] + 1e-9)
        use: BoolArray = np.asarray(in_shape & keeps.any(axis=1), bool)
        result: BoolArray = np.where(use[:, None], keeps, mask)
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
