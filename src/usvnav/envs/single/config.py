"""The single-USV task's configuration: its actions, observation sizes and every setting of :class:`SingleUSVConfig`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from usvnav.envs import rewards as R
from usvnav.validate import MAX_EPISODE_STEPS, MAX_STEP_PX, positive_int, step_length

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

SINGLE_ACTIONS_DEG = np.arange(-60, 61, 10, dtype=np.float64)
"""The 13 heading changes of eq. (7): index 0 = -60 deg (starboard, clockwise), 6 = straight on, 12 = +60 deg."""
SINGLE_ACTIONS_RAD = np.deg2rad(SINGLE_ACTIONS_DEG)
OBS_DIM = 3
SEA_OBS_DIM = 2
"""Features a current adds to the observation: the local current along and across the heading, over the speed."""
CHART_OBS_DIM = 3
"""Features ``observation="chart"`` adds: cos, sin of the geodesic's descent relative to the heading and
``g / (g + CHART_SCALE_PX)`` of the geodesic distance to go."""
CHART_SCALE_PX = 100.0
CURRENT_OBS_BOUND = 4.0
"""Bound of those features (a current four times the vessel's speed)."""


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

    vessel: Literal["paper", "otter"] = "paper"
    """Vessel model (:mod:`usvnav.sea.vessel`): ``paper`` turns at once and sails straight (the paper's
    kinematics), ``otter`` is the Otter USV's heading response (Nomoto T = 1 s, yaw rate <= 10 deg/s)."""
    current: str | None = field(default=None, metadata={"metavar": "SPEC"})
    """Sea current field (:mod:`usvnav.sea.currents`): uniform:SPEED,DIR | vortices:N,SEED[,EDGE] |
    tidal:PEAK,flood|ebb|HOURS | file:PATH; m/s, degrees true it flows to. None: calm water."""
    wind: str | None = field(default=None, metadata={"metavar": "SPEED,DIR"})
    """Wind as SPEED,DIR (m/s, degrees true it blows from): a leeway drift of 3% of its speed, downwind."""
    track_segments: int = 8
    """Straight ground-track segments per step with a current or a turning vessel, each tested for collision."""
    observation: Literal["pose", "chart"] = "pose"
    """``pose``: the paper's (x, y, phi), normalised (plus the current where there is one); ``chart`` adds what
    a chart tells a vessel: the fast-marching geodesic's descent relative to the heading (cos, sin) and the
    geodesic distance to go, ``g / (g + 100 px)`` (for missions from many starts round land)."""
    current_probes: int = 0
    """With a current, also observe it at this many points one step away round the vessel (evenly spaced,
    dead ahead first, anticlockwise), each along and across the heading over the vessel's speed: where the
    stream is weaker or fairer nearby, which the local current alone cannot tell (0: the local current only)."""
    random_time: bool = False
    """Start each training episode at a random time of the M2 tidal cycle (training over tidal phases; an
    episode from a given start, as evaluation's, begins at time 0)."""

    @property
    def obs_dim(self) -> int:
        chart = CHART_OBS_DIM if self.observation == "chart" else 0
        sea = SEA_OBS_DIM * (1 + self.current_probes) if self.current or self.wind else 0
        return OBS_DIM + sea + chart

    @property
    def sea(self) -> bool:
        """Whether a step goes through the vessel model's integrator (else the paper's kinematics exactly)."""
        return bool(self.current or self.wind) or self.vessel != "paper"

    def __post_init__(self) -> None:
        step_length("speed", self.speed)
        positive_int("max_steps", self.max_steps, maximum=MAX_EPISODE_STEPS)
        positive_int("safety_half", self.safety_half, minimum=0, maximum=MAX_STEP_PX)
        share = self.random_start_share
        if isinstance(share, bool) or not isinstance(share, int | float) or not 0.0 <= share <= 1.0:
            raise ValueError(f"random_start_share must be a number in [0, 1], got {share!r}")
        positive_int("track_segments", self.track_segments, maximum=1000)
        positive_int("current_probes", self.current_probes, minimum=0, maximum=64)
        for name in ("current", "wind"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, str) or not v.strip()):
                raise ValueError(f"{name} must be a spec string or None, got {v!r}")
