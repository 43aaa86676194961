"""The formation task's configuration: the joint actions, the observation sizes, the reward coefficients and
every setting of :class:`FormationConfig`, with eq. (15)'s position rules."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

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
CONTINUOUS_TABLE = np.vstack([JOINT_TABLE, [[3, 3, 3], [4, 4, 4]]])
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
