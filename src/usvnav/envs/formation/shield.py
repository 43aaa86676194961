"""The formation's safety and shape shields (usvnav's; off in the paper's MDP): which joint actions keep every
vessel clear of land for a few steps (a lookahead over the heading trees, with the viability lattice behind it),
apart from each other, and in or towards its triangle. A mixin of :class:`usvnav.envs.formation.core.FormationCore`
(``shield``, ``viability``, ``shape_shield`` of :class:`usvnav.envs.formation.config.FormationConfig`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.formation.config import CONTINUOUS_TABLE, JOINT_TABLE, N_JOINT, VESSEL_ACTIONS_RAD, FormationConfig
from usvnav.envs.shape import (
    NARROWS_CAP,
    PAIRS,
    pair_distances,
    passage_width,
    range_error,
)
from usvnav.envs.viability import ViabilityTable
from usvnav.maps.geometry import CollisionRaster, segment_hits_box
from usvnav.maps.grid import Scenario
from usvnav.sea.kinematics import advance, wrap_angle

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def heading_spread(phi: FloatArray) -> FloatArray:
    """The largest pairwise difference (rad, wrapped) of the three headings in the last axis of ``phi``."""
    d = [np.abs(wrap_angle(phi[..., i] - phi[..., j])) for i, j in PAIRS]
    result: FloatArray = np.maximum(np.maximum(d[0], d[1]), d[2])
    return result


class FormationShield:
    """The shield's methods of :class:`usvnav.envs.formation.core.FormationCore`, on the poses and tables it
    holds (declared here)."""

    config: FormationConfig
    scenario: Scenario
    raster: CollisionRaster
    shielded: bool
    x: FloatArray
    y: FloatArray
    phi: FloatArray
    _lo: FloatArray
    _hi: FloatArray
    _shield_raster: CollisionRaster
    _viability: ViabilityTable | None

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
        mask = self._shield_columns(self.x, self.y, self.phi, first, CONTINUOUS_TABLE)
        joint = first[:, np.arange(3), CONTINUOUS_TABLE]  # (n, 29, 3) each column's turns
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
        now = heading_spread(phi)  # (n,)
        after = heading_spread(phi[:, None, :] + turns)  # (n, J)
        keeps = mask & (after <= now[:, None] + 1e-9)
        use: BoolArray = np.asarray(in_shape & keeps.any(axis=1), bool)
        result: BoolArray = np.where(use[:, None], keeps, mask)
        return result
