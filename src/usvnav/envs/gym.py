"""Gymnasium wrappers over the batched cores: ``usvnav/SingleUSV-v0``, ``usvnav/FormationUSV-v0``,
``usvnav/Generalist-v0`` and their native vector envs. The physics lives in the cores; these classes only
translate the API."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from numpy.typing import NDArray

from usvnav.envs import ENV_CONFIGS, make_core
from usvnav.envs.core import BatchedCore
from usvnav.envs.formation import FormationCore
from usvnav.envs.generalist import GeneralistCore
from usvnav.envs.single import OBS_DIM, SingleUSVCore
from usvnav.maps import DEFAULT_MAP, OccupancyGrid, Scenario, load_map
from usvnav.maps.io import grid_from_array
from usvnav.maps.missions import mission_pool
from usvnav.validate import from_mapping


def _resolve_map(map: str | Path | OccupancyGrid | NDArray[Any]) -> OccupancyGrid:
    if isinstance(map, OccupancyGrid):
        return map
    if isinstance(map, np.ndarray):
        return grid_from_array(map)
    return load_map(map)


def _scenario(
    grid: OccupancyGrid,
    start: tuple[float, float, float] | None,
    goal: tuple[float, float] | None,
    goal_half: float | None,
) -> Scenario:
    with_mission = grid.with_mission(start, goal, goal_half)
    if with_mission is None:
        raise ValueError(f"map {grid.name!r} has no default scenario: give start=(x, y, phi) and goal=(x, y)")
    return with_mission.scenario  # type: ignore[return-value]


def task_config(kind: str, settings: dict[str, Any]) -> Any:
    """The task config of ``kind`` from keyword arguments: its field names (``max_episode_steps`` for
    ``max_steps``, Gymnasium's name), ``rewards`` as a config or a dict of coefficients; numbers and lists are
    coerced to the fields' types (:func:`usvnav.validate.from_mapping`, as ``config.json`` is read). Unknown
    keywords are a ValueError naming them."""
    cls = ENV_CONFIGS[kind]
    settings = dict(settings)
    if "max_episode_steps" in settings:
        settings["max_steps"] = settings.pop("max_episode_steps")
    return from_mapping(cls, settings)


def make_task_core(
    kind: str,
    num_envs: int,
    autoreset: bool = True,
    map: str | Path | OccupancyGrid | NDArray[Any] = DEFAULT_MAP,
    start: tuple[float, float, float] | None = None,
    goal: tuple[float, float] | None = None,
    goal_half: float | None = None,
    **settings: Any,
) -> BatchedCore:
    """The batched core of task ``kind`` from the keyword arguments the registered envs accept: the map, an
    optional mission (``start``, ``goal``, ``goal_half``; default the map's own) and any field of the task's
    config (:class:`usvnav.envs.SingleUSVConfig` or :class:`usvnav.envs.FormationConfig`)."""
    grid = _resolve_map(map)
    config = task_config(kind, settings)
    return make_core(config, grid, num_envs, _scenario(grid, start, goal, goal_half), autoreset)


def make_single_core(num_envs: int, autoreset: bool = True, **kwargs: Any) -> SingleUSVCore:
    """:func:`make_task_core` of the single USV."""
    core = make_task_core("single", num_envs, autoreset, **kwargs)
    assert isinstance(core, SingleUSVCore)
    return core


def make_formation_core(num_envs: int, autoreset: bool = True, **kwargs: Any) -> FormationCore:
    """:func:`make_task_core` of the formation."""
    core = make_task_core("formation", num_envs, autoreset, **kwargs)
    assert isinstance(core, FormationCore)
    return core


def core_spaces(core: BatchedCore, continuous: bool = False) -> tuple[spaces.Box, spaces.Discrete | spaces.Box]:
    """The core's observation box and its discrete actions, or (``continuous``) its box of heading changes in
    [-1, 1] per vessel (fractions of the turn limit)."""
    lo, hi = core.observation_bounds()
    if continuous:
        if not core.action_dim:
            raise ValueError(f"the {core.kind} task has no continuous action")
        act: spaces.Discrete | spaces.Box = spaces.Box(-1.0, 1.0, (core.action_dim,), np.float32)
    else:
        act = spaces.Discrete(core.n_actions)
    return spaces.Box(lo, hi, dtype=np.float32), act


class _CoreEnv(gym.Env[NDArray[np.float32], np.int64]):
    """One episode of a batched core (N = 1, no auto-reset) behind the Gymnasium ``Env`` API."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    @staticmethod
    def _make(num_envs: int, autoreset: bool, **kwargs: Any) -> BatchedCore:
        raise NotImplementedError

    def __init__(self, render_mode: str | None = None, continuous: bool = False, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.core = self._make(1, False, **kwargs)
        self.continuous = bool(continuous)
        self.observation_space, self.action_space = core_spaces(self.core, self.continuous)  # type: ignore[assignment]
        self.render_mode = render_mode
        self._trail: list[np.ndarray] = []

    def _poses(self) -> np.ndarray:
        return np.stack([self.core.x[0], self.core.y[0]], axis=-1).reshape(-1, 2)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        # The core's generator is the env's, so the only randomness is self.np_random.
        self.core.rng = self.np_random
        start = (options or {}).get("start")
        self.core.reset_envs(np.arange(1), start=tuple(start) if start is not None else None)
        self._trail = [self._poses()]
        return self.core.observe()[0], {"action_mask": self.action_masks().astype(np.int8)}

    def action_masks(self) -> NDArray[np.bool_]:
        """The actions allowed now (all unless the env is shielded): what sb3-contrib's ``MaskablePPO`` asks."""
        return self.core.mask[0].copy()

    def step(self, action: Any) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        if self.continuous:
            # Any finite vector of the box's shape; values beyond [-1, 1] are clipped to the turn limit.
            if np.shape(action) != self.action_space.shape:
                raise ValueError(f"{action!r} invalid: not an action of {self.action_space}")
            out = self.core.step_continuous(np.asarray(action, np.float64).reshape(1, -1))
        elif isinstance(action, bool | np.bool_) or not self.action_space.contains(action):
            raise ValueError(f"{action!r} ({type(action).__name__}) invalid: not an action of {self.action_space}")
        else:
            out = self.core.step(np.asarray([action], np.int64).reshape(1))
        self._trail.append(self._poses())
        info = {
            "success": bool(out.success[0]),
            "collision": bool(out.collision[0]),
            "reward_terms": {k: float(v[0]) for k, v in out.terms.items()},
            "action_mask": out.mask[0].astype(np.int8),
        }
        return out.obs[0], float(out.reward[0]), bool(out.terminated[0]), bool(out.truncated[0]), info

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        if self.render_mode != "rgb_array":
            return None
        grid = self.core.grid
        img = np.where(grid.occ[::-1, :, None], 0, 255).astype(np.uint8).repeat(3, axis=2)
        s = self.core.scenario
        h = grid.height
        gx0, gx1 = int(max(s.goal[0] - s.goal_half, 0)), int(min(s.goal[0] + s.goal_half, grid.width - 1))
        gy0, gy1 = int(max(s.goal[1] - s.goal_half, 0)), int(min(s.goal[1] + s.goal_half, h - 1))
        img[h - 1 - gy1 : h - gy0, gx0 : gx1 + 1] = (255, 215, 0)
        colours = ((220, 0, 0), (31, 119, 180), (230, 180, 0))
        for poses in self._trail:
            for k, (x, y) in enumerate(poses):
                ix, iy = int(math.floor(x)), int(math.floor(y))
                if 0 <= ix < grid.width and 0 <= iy < h:
                    img[max(h - 1 - iy - 2, 0) : h - iy + 2, max(ix - 2, 0) : ix + 3] = colours[k % 3]
        return img


class SingleUSVEnv(_CoreEnv):
    """Single-USV path planning on a raster map (Zhou et al. 2019, section III-B).

    ## Description
    A vessel with constant surge speed ``v`` (px/step) chooses a heading change each step and must reach the
    square goal area without touching land or leaving the map. World frame: origin at the map's south-west
    corner, x east, y north, 1 unit = 1 px; headings counter-clockwise from +x.

    ## Action Space
    ``Discrete(13)``: heading change ``-60 + 10 * a`` degrees (0 = -60 deg, 6 = straight on, 12 = +60 deg).
    With ``continuous=True``: ``Box(-1, 1, (1,))``, the heading change as a fraction of 60 deg (values beyond
    +-1 are clipped), for continuous-action learners such as SAC.

    ## Observation Space
    ``Box(3,)`` float32, the paper's 3-feature state normalised:

    | index | observation | min | max |
    |---|---|---|---|
    | 0 | x / W | 0 | 1 |
    | 1 | y / H | 0 | 1 |
    | 2 | phi / pi | -1 | 1 |

    ## Rewards
    The sum of five terms, each reported in ``info["reward_terms"]`` (coefficients:
    :class:`usvnav.envs.rewards.SingleRewardConfig`): ``terminal`` on entering the goal area; ``obstacle`` when
    the straight segment to the next position touches an obstacle or off-map cell (Fig. 4b-c, exact raster
    test); ``heading`` (eq. 9) ``-l_dphi |a| - l_phi0 |wrap(phi' - phi0)|`` with ``phi0`` the bearing from the
    current position to the goal; ``distance`` (eq. 10) ``-l_dist * ||(x', y') - goal||``; ``safety`` when an
    obstacle lies in the 21 x 21 px square around the next position.

    ## Starting State
    The scenario start ``(x, y, phi)`` of the map (top-left for the paper maps), ``options={"start": (x, y,
    phi)}`` in :meth:`reset`, or a random safe water cell with ``random_start=True``.

    ## Episode End
    ### Termination
    Entering the goal area (the step's segment meets the square; ``info["success"]``) or a collision
    (``info["collision"]``; a collision on the same step as goal entry is a collision).
    ### Truncation
    After ``max_episode_steps`` steps (default 150).

    ## Action Masks
    ``info["action_mask"]`` (int8, 13) and :meth:`action_masks` (bool): all ones (the single USV is unshielded);
    the same interface as the shielded formation, for mask-aware learners.

    ## Arguments
    ``map`` (name, ``.png``/``.npy`` path, :class:`OccupancyGrid` or a bool array ``occ[iy, ix]`` with row 0
    south; default ``"complex"``), ``start``, ``goal``, ``goal_half`` (default: the map's mission),
    ``render_mode`` (``"rgb_array"``), and any field of :class:`usvnav.envs.SingleUSVConfig` by name:
    ``speed`` (px/step, default 50), ``max_episode_steps`` (or ``max_steps``), ``rewards`` (config or dict of
    coefficients), ``safety_half``, ``random_start``.

    ## Version History
    * v0: initial version. The default ``speed`` is 50 px/step (Fig. 10(d)), as for ``usvnav train single``;
      builds before the configuration refactor defaulted this env to 30.
    """

    _make = staticmethod(lambda num_envs, autoreset, **kw: make_single_core(num_envs, autoreset, **kw))


class FormationUSVEnv(_CoreEnv):
    """Three-USV leader-follower formation path planning (Zhou et al. 2019, section III-C).

    ## Description
    A leader and two followers with a common constant surge speed ``v`` (px/step) are steered by one centralised
    controller; the leader must reach the goal area while the formation keeps (``mode="fixed"``) or flexibly
    varies (``mode="flexible"``) its triangle, without any vessel touching land, leaving the map, or coming
    closer than ``min_separation`` to another vessel.

    ## Action Space
    ``Discrete(27)``: joint action ``9 * a_leader + 3 * a_follower1 + a_follower2``, each ``a`` in
    ``{0: -10 deg, 1: 0 deg, 2: +10 deg}`` (0 = all turn clockwise, 13 = all straight on, 26 = all
    anticlockwise; the paper's Table 3 numbers them 1..27). With ``continuous=True``: ``Box(-1, 1, (3,))``, each
    vessel's heading change as a fraction of 10 deg; with a shield, turns it forbids are replaced by the nearest it
    allows (``FormationCore.shield_turns``).

    ## Observation Space
    ``Box(9,)`` float32: ``(x_i / W, y_i / H, phi_i / pi)`` for the leader, follower 1 and follower 2 (eq. 11).

    ## Rewards
    The sum of six terms in ``info["reward_terms"]`` (:class:`usvnav.envs.formation.FormationRewardConfig`):
    ``terminal`` when the leader enters the goal area; ``obstacle`` per colliding vessel and per too-close pair
    (stacked); ``distance`` ``-l (|x0 - xg| + |y0 - yg|)`` (eq. 13); ``formation_distance`` per pair outside its
    range D1, D2, D3 (eq. 14); ``formation_position`` per broken orientation rule (eq. 15: follower 2 above the
    leader and follower 1, leader right of follower 1); ``action`` when the next headings differ (fixed mode).

    ## Starting State
    The leader at the scenario start, the followers at ``offsets`` from it, all with the start heading;
    ``options={"start": (x, y, phi)}`` moves the leader; the start triangle must obey the formation rules.

    ## Episode End
    ### Termination
    The leader enters the goal area with no collision (``info["success"]``), or any collision.
    ### Truncation
    After ``max_episode_steps`` steps (default 150).

    ## Action Masks
    With ``shield=K`` the safety shield forbids joint actions after which some vessel has no collision-free
    continuation of K steps; ``info["action_mask"]`` (int8, 27, in :meth:`reset` and :meth:`step`) and
    :meth:`action_masks` (bool) say which are allowed (all ones without a shield). sb3-contrib's
    ``MaskablePPO`` trains on it directly.

    ## Arguments
    ``map``, ``start``, ``goal``, ``goal_half``, ``render_mode``, and any field of
    :class:`usvnav.envs.FormationConfig` by name: ``mode`` ("fixed" or "flexible", default "flexible"),
    ``speed`` (default 30), ``max_episode_steps``, ``rewards``, ``ranges``, ``offsets``, ``min_separation``,
    ``random_start``, ``observation``, ``shield``, ``viability``, ``progress_metric``, ...

    ## Version History
    * v0: initial version.
    """

    _make = staticmethod(lambda num_envs, autoreset, **kw: make_formation_core(num_envs, autoreset, **kw))


def make_generalist_core(
    num_envs: int,
    autoreset: bool = True,
    map: str | Path | OccupancyGrid | NDArray[Any] | None = None,
    missions: list[Scenario] | None = None,
    **settings: Any,
) -> GeneralistCore:
    """The generalist's core: on its generated training maps (``map`` None: the training distribution of
    ``usvnav train generalist``), or on one map with missions drawn from that map's own pool, or given
    ``missions`` on it. ``speed`` may be one number (px per step) or the (least, most) of
    :class:`usvnav.envs.generalist.GeneralistConfig`."""
    if isinstance(settings.get("speed"), int | float):
        settings["speed"] = (float(settings["speed"]), float(settings["speed"]))
    config = task_config("generalist", settings)
    if map is None:
        if missions:
            raise ValueError("missions are given on a map: give map=... as well")
        return GeneralistCore.from_config(config, None, num_envs, autoreset=autoreset)
    grid = _resolve_map(map)
    pool = mission_pool(grid, missions) if missions else None
    return GeneralistCore([grid], num_envs, config, autoreset, pool=pool)


class GeneralistEnv(_CoreEnv):
    """One USV on any map and mission, sensing its surroundings (the policy ``usvnav plan rl`` ships).

    ## Description
    The single USV of ``usvnav/SingleUSV-v0`` with the observation of a vessel that does not know the map in
    advance: range readings around it, its goal, its speed and (``chart=True``) what its chart says about the
    way to the goal. Each episode is a new mission: on the generated training maps by default, or on one
    ``map`` (missions from its own pool, or the one of ``start`` and ``goal``).

    ## Action Space
    ``Discrete(13)``: heading change ``-60 + 10 * a`` degrees, as the single USV.

    ## Observation Space
    ``Box(obs_dim,)`` float32 (:attr:`usvnav.envs.generalist.GeneralistConfig.obs_dim`: 32 with the defaults): the
    ``n_rays`` range readings over the sensor range, the goal's bearing and distance, the speed, the previous
    action and the chart's descent direction and distance to go; bounds from the core.

    ## Rewards
    :class:`usvnav.envs.generalist.GeneralistRewardConfig`: arrival, collision, progress along the geodesic,
    a step cost; each term in ``info["reward_terms"]``.

    ## Starting State
    A mission drawn from the pool (a start with geodesic length in ``mission_px``, heading within 90 deg of
    the goal's bearing), or the fixed ``start`` on ``map``.

    ## Episode End
    ### Termination
    Entering the goal area (``info["success"]``) or a collision (``info["collision"]``).
    ### Truncation
    After ``max_episode_steps`` steps (default 200).

    ## Action Masks
    With ``shield=K`` (default 2) ``info["action_mask"]`` and :meth:`action_masks` hold the heading changes
    after which some sequence of ``K - 1`` further moves stays clear.

    ## Arguments
    ``map`` (None: the generated training maps; a name, file, :class:`OccupancyGrid` or bool array), ``start``,
    ``goal``, ``goal_half`` (a fixed mission on ``map``), and any field of
    :class:`usvnav.envs.generalist.GeneralistConfig` by name (``speed`` also as one number, ``train_maps``,
    ``shield``, ``n_rays``, ...). Without a ``map`` the env builds the training run's generated maps and their
    mission pools (``train_maps``, 192 by default: slow to build; pass fewer for a quick env). No rendering.

    ## Version History
    * v0: initial version.
    """

    metadata = {"render_modes": [], "render_fps": 4}

    def __init__(
        self,
        render_mode: str | None = None,
        map: str | Path | OccupancyGrid | NDArray[Any] | None = None,
        start: tuple[float, float, float] | None = None,
        goal: tuple[float, float] | None = None,
        goal_half: float | None = None,
        **settings: Any,
    ) -> None:
        self._mission: Scenario | None = None
        if start is not None or goal is not None:
            if map is None:
                raise ValueError("a start and a goal are a mission on a map: give map=... as well")
            grid = _resolve_map(map)
            map, self._mission = grid, _scenario(grid, start, goal, goal_half)
        missions = [self._mission] if self._mission is not None else None
        super().__init__(render_mode, map=map, missions=missions, **settings)

    _make = staticmethod(lambda num_envs, autoreset, **kw: make_generalist_core(num_envs, autoreset, **kw))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, info = super().reset(seed=seed, options=options)
        if self._mission is None:
            return obs, info
        core = self.core
        assert isinstance(core, GeneralistCore)
        core.set_missions(np.zeros(1, np.int64), np.array([self._mission.start]), core.speed[:1])
        self._trail = [self._poses()]
        return core.observe()[0], {"action_mask": self.action_masks().astype(np.int8)}


class _CoreVectorEnv(VectorEnv[NDArray[np.float32], NDArray[np.int64], NDArray[np.float32]]):
    """A batched core behind Gymnasium's ``VectorEnv`` API (same-step auto-reset).

    When sub-env ``i`` ends, the returned observation is already the first of its next episode; the final
    observation is in ``info["final_obs"][i]`` and its outcome in ``info["final_info"]`` (Gymnasium's
    ``AutoresetMode.SAME_STEP``, with the ``_final_obs`` / ``_final_info`` masks). Seeds are SyncVectorEnv's: an
    int ``s`` seeds sub-env ``i`` with ``s + i``, a list gives each its own, and every sub-env draws its random
    starts from its own generator, so the native env and ``SyncVectorEnv(..., autoreset_mode=SAME_STEP)`` step
    alike (tested). ``info`` also carries
    ``success``, ``collision`` and ``reward_terms`` as arrays, ``action_mask`` (N, n_actions) of the returned
    observations and, where episodes ended, ``final_action_mask`` of the final ones.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}
    _make: Any = None

    def __init__(self, num_envs: int = 1, continuous: bool = False, **kwargs: Any) -> None:
        self.core = type(self)._make(num_envs, True, **kwargs)
        self.num_envs = num_envs
        self.continuous = bool(continuous)
        self.single_observation_space, self.single_action_space = core_spaces(self.core, self.continuous)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        if isinstance(seed, list | tuple):
            if len(seed) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds, got a list of {len(seed)}")
            seeds: list[int | None] = list(seed)
        else:
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]  # as SyncVectorEnv does
        super().reset(seed=seeds[0])
        self.core.rng = self.np_random
        if seed is not None or self.core.env_rngs is None:
            self.core.env_rngs = [gym.utils.seeding.np_random(s)[0] for s in seeds]
        self.core.reset_envs(np.arange(self.num_envs))
        return self.core.observe(), {"action_mask": self.core.mask.astype(np.int8)}

    def step(  # type: ignore[override]
        self, actions: NDArray[np.int64]
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        # the core refuses non-integer, out-of-range or misshapen indices, and misshapen or NaN continuous actions
        out = self.core.step_continuous(np.asarray(actions)) if self.continuous else self.core.step(np.asarray(actions))
        info: dict[str, Any] = {
            "success": out.success,
            "collision": out.collision,
            "reward_terms": out.terms,
            "action_mask": out.mask.astype(np.int8),
        }
        done = out.terminated | out.truncated
        if done.any():
            info["final_obs"] = out.final_obs  # rows where ``_final_obs`` is False equal ``obs``
            info["_final_obs"] = done
            info["final_info"] = {"success": out.success, "_success": done, "collision": out.collision,
                                  "_collision": done}  # fmt: skip
            info["_final_info"] = done
            info["final_action_mask"] = out.final_mask.astype(np.int8)
        return out.obs, out.reward, out.terminated, out.truncated, info


class SingleUSVVectorEnv(_CoreVectorEnv):
    """The native batched vector env of ``usvnav/SingleUSV-v0``."""

    _make = SingleUSVEnv._make


class FormationUSVVectorEnv(_CoreVectorEnv):
    """The native batched vector env of ``usvnav/FormationUSV-v0``."""

    _make = FormationUSVEnv._make


class GeneralistVectorEnv(_CoreVectorEnv):
    """The native batched vector env of ``usvnav/Generalist-v0`` (missions drawn from the pool)."""

    _make = staticmethod(lambda num_envs, autoreset, **kw: make_generalist_core(num_envs, autoreset, **kw))


__all__ = [
    "OBS_DIM",
    "FormationUSVEnv",
    "FormationUSVVectorEnv",
    "GeneralistEnv",
    "GeneralistVectorEnv",
    "SingleUSVEnv",
    "SingleUSVVectorEnv",
    "make_formation_core",
    "make_generalist_core",
    "make_single_core",
    "make_task_core",
]
