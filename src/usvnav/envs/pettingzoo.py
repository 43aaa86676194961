"""PettingZoo ``ParallelEnv`` view of the formation: each vessel is an agent with ``Discrete(3)``.

A thin wrapper over :class:`usvnav.envs.formation.FormationCore` (N = 1): the three agents' actions are
assembled into the joint action ``9 * a_leader + 3 * a_follower_1 + a_follower_2`` of the centralised MDP. Every
agent observes the full 9-feature formation state and receives the shared team reward, as in the paper's
centralised scheme; ``infos[agent]`` carries ``success``, ``collision``, ``reward_terms`` and, from the shield
(``shield=K``), ``action_mask``: the agent's own actions (int8, 3) that some allowed joint action uses, and
``joint_action_mask`` (int8, 27), the allowed joint actions themselves (a per-agent mask alone cannot say which
combinations are safe; a centralised controller should use the joint one).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from usvnav.envs.formation import JOINT_TABLE, VESSEL_NAMES, joint_action
from usvnav.envs.gym import core_spaces, make_formation_core


class FormationParallelEnv(ParallelEnv[str, np.ndarray, int]):
    """Three agents (``leader``, ``follower_1``, ``follower_2``); keyword arguments as ``FormationUSV-v0``."""

    metadata = {"name": "usvnav_formation_v0", "render_modes": []}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported (none is: use FormationUSV-v0 to render)")
        self.render_mode = None
        self.core = make_formation_core(1, autoreset=False, **kwargs)
        self.possible_agents = list(VESSEL_NAMES)
        self.agents: list[str] = []
        obs_space, _ = core_spaces(self.core)
        self._obs_space = obs_space
        self._act_space = spaces.Discrete(3)
        self._rng = np.random.default_rng()

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._act_space

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._act_space.seed(seed)
        self.core.rng = self._rng
        start = (options or {}).get("start")
        self.core.reset_envs(np.arange(1), start=tuple(start) if start is not None else None)
        self.agents = list(self.possible_agents)
        obs = self.core.observe()[0]
        return {a: obs.copy() for a in self.agents}, {a: self._masks(k) for k, a in enumerate(self.agents)}

    def _masks(self, vessel: int) -> dict[str, np.ndarray]:
        joint = self.core.mask[0]
        own = np.zeros(3, np.int8)
        own[JOINT_TABLE[joint, vessel]] = 1
        return {"action_mask": own, "joint_action_mask": joint.astype(np.int8)}

    def step(self, actions: dict[str, int]) -> tuple[dict, dict, dict, dict, dict]:
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions missing for agent(s) {missing}")
        for agent in VESSEL_NAMES:
            act = actions[agent]
            if isinstance(act, bool | np.bool_) or not self._act_space.contains(act):
                raise ValueError(f"{act!r} ({type(act).__name__}) invalid for {agent}: not an action of Discrete(3)")
        a0, a1, a2 = (np.asarray(actions[a], np.int64) for a in VESSEL_NAMES)
        joint = joint_action(a0, a1, a2)
        out = self.core.step(np.array([joint], np.int64))
        obs = out.obs[0]
        reward = float(out.reward[0])
        term, trunc = bool(out.terminated[0]), bool(out.truncated[0])
        info = {
            "success": bool(out.success[0]),
            "collision": bool(out.collision[0]),
            "reward_terms": {k: float(v[0]) for k, v in out.terms.items()},
        }
        agents = self.agents
        result = (
            {a: obs.copy() for a in agents},
            {a: reward for a in agents},
            {a: term for a in agents},
            {a: trunc for a in agents},
            {a: {**info, **self._masks(k)} for k, a in enumerate(agents)},
        )
        if term or trunc:
            self.agents = []
        return result

    def render(self) -> None:
        return None

    def close(self) -> None:
        return None


def parallel_env(**kwargs: Any) -> FormationParallelEnv:
    """PettingZoo-style constructor."""
    return FormationParallelEnv(**kwargs)
