"""Reward terms of the single-USV MDP (paper III-B-3, eqs. 9-10), one function per term, batched.

The paper gives no coefficient values. The defaults below train reliably with the paper's DQN settings and keep
the ordering the paper asks for: ``|obstacle|`` is the largest penalty. With ``gamma = 0.9`` the discounted sum
of distance penalties far from the goal (about ``0.6 / (1 - 0.9) = 6``) stays below ``|obstacle| = 10``, so
ending an episode by collision is never the cheaper way out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from usvnav.sea.kinematics import wrap_angle
from usvnav.validate import check_rewards

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class SingleRewardConfig:
    """Coefficients of the single-USV reward (paper eqs. 9-10 and section III-B-3)."""

    terminal: float = 10.0
    """r_terminal: reward on entering the goal area (positive)."""
    obstacle: float = -10.0
    """r_obstacle: reward for a collision with land or the map edge, at the next position or along the route."""
    l_dphi: float = 0.01
    """lambda_dphi (per rad): weight of the heading-change penalty -lambda |phi' - phi| (eq. 9)."""
    l_phi0: float = 0.05
    """lambda_phi0 (per rad): weight of the reference-heading penalty -lambda |wrap(phi' - phi0)| (eq. 9)."""
    l_dist: float = 1e-3
    """lambda_distance (per px): weight of the distance penalty -lambda ||(x', y') - goal|| (eq. 10)."""
    safety: float = -0.5
    """r_sur: reward when any obstacle lies in the safety square around the next position (negative)."""
    arrival_heading: float | None = None
    """Fixed reference heading phi0 (rad). None: the bearing from the vessel's current position to the goal."""
    progress: float = 0.0
    """Weight (per px) of a geodesic progress term ``progress * (g(s) - g(s'))``, g the fast-marching distance
    to the goal area through water (not in the paper; 0: off, the paper's reward). For missions round land, where
    the Euclidean distance and the goal bearing point into it (a harbour entered from the sea)."""

    def __post_init__(self) -> None:
        check_rewards(self, "reward coefficient")
        if self.progress < 0:
            raise ValueError(f"reward coefficient progress must be >= 0, got {self.progress}")
        if self.terminal <= 0:
            raise ValueError(f"reward coefficient terminal must be > 0, got {self.terminal}")
        if self.obstacle >= 0 or self.safety > 0:
            raise ValueError("reward coefficients obstacle and safety must be negative (obstacle < 0, safety <= 0)")
        if min(self.l_dphi, self.l_phi0, self.l_dist) < 0:
            raise ValueError("reward weights l_dphi, l_phi0 and l_dist must be >= 0")
        if self.arrival_heading is not None and not np.isfinite(self.arrival_heading):
            raise ValueError(f"arrival_heading must be finite or None, got {self.arrival_heading}")


def terminal_term(success: BoolArray, cfg: SingleRewardConfig) -> FloatArray:
    """r_terminal on entering the goal area, else 0."""
    return np.where(success, cfg.terminal, 0.0)


def obstacle_term(collision: BoolArray, value: float) -> FloatArray:
    """r_obstacle on collision (next state or along the route, Fig. 4b-c), else 0."""
    return np.where(collision, value, 0.0)


def heading_term(
    phi: FloatArray, phi_next_unwrapped: FloatArray, phi_ref: FloatArray, cfg: SingleRewardConfig
) -> FloatArray:
    """r_phi = -l_dphi |phi' - phi| - l_phi0 |wrap(phi' - phi0)| (eq. 9).

    ``phi_next_unwrapped`` is ``phi + a`` before wrapping, so the first part is exactly the turn ``|a|``; the
    second compares angles on the circle (the paper's plain difference would jump by 2 pi at the wrap).
    """
    turn = np.abs(phi_next_unwrapped - phi)
    off = np.abs(wrap_angle(phi_next_unwrapped - phi_ref))
    result: FloatArray = -cfg.l_dphi * turn - cfg.l_phi0 * off
    return result


def distance_term(x: FloatArray, y: FloatArray, gx: float, gy: float, cfg: SingleRewardConfig) -> FloatArray:
    """r_distance = -l_dist * sqrt((x' - x_g)^2 + (y' - y_g)^2) (eq. 10)."""
    result: FloatArray = -cfg.l_dist * np.hypot(x - gx, y - gy)
    return result


def safety_term(unsafe: BoolArray, value: float) -> FloatArray:
    """r_sur when an obstacle lies in the safety square around the next position (side ``2 * safety_half + 1``
    px, the paper's 21 px by default), else 0."""
    return np.where(unsafe, value, 0.0)
