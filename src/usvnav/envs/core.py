"""What every batched core shares: the step result, validation, the episode counters, seeding, action masks and
the end of a step (termination, truncation, same-step auto-reset).

A core holds N independent episodes as a struct of arrays (``x``, ``y``, ``phi`` of shape (N,) for one vessel
per episode, (N, V) for V vessels) and advances all of them in one :meth:`BatchedCore.step`. Subclasses own the
physics and the rewards; the trainers, the Gymnasium vector env and the PettingZoo view see only this interface.
"""

from __future__ import annotations

import copy
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from usvnav.maps.geometry import CollisionRaster
from usvnav.maps.grid import MapError, OccupancyGrid, Scenario

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class StepBatch(NamedTuple):
    """What :meth:`BatchedCore.step` returns, all arrays of length N.

    ``obs`` is the observation to act on next (after auto-reset where an episode ended); ``final_obs`` is the
    observation reached by this step (what the TD target bootstraps from). ``mask`` and ``final_mask`` (N,
    n_actions) are the actions allowed in ``obs`` and in ``final_obs``: all True unless the core is shielded.
    """

    obs: NDArray[np.float32]
    final_obs: NDArray[np.float32]
    reward: FloatArray
    terminated: BoolArray
    truncated: BoolArray
    success: BoolArray
    collision: BoolArray
    terms: dict[str, FloatArray]
    mask: BoolArray
    final_mask: BoolArray


class BatchedCore:
    """The shared part of the batched MDPs (see the module docstring)."""

    kind: ClassVar[str] = ""
    """"single" or "formation": the name of the task in run configs and eval JSON."""
    vessel_names: ClassVar[tuple[str, ...]] = ()
    n_actions: ClassVar[int] = 0
    action_dim: ClassVar[int] = 0
    """Dimensions of the continuous action (:meth:`step_continuous`), one heading change per vessel; 0: none."""
    needs_scenario: ClassVar[bool] = True
    """Whether the core plays the map's one mission (False: the core draws its own missions)."""
    obs_dim = 0
    x: FloatArray
    y: FloatArray
    phi: FloatArray
    raster: CollisionRaster
    """The map's exact collision raster, shared by the physics, the shield and the metrics."""
    last_track: tuple[FloatArray, FloatArray] | None = None
    """The ground track (xs, ys), each (K + 1, N), of the last step where a step is not one straight segment (a
    vessel model or a current); None: the step was straight."""

    def __init__(
        self, grid: OccupancyGrid, num_envs: int, config: Any, scenario: Scenario | None, autoreset: bool
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs}")
        scenario = scenario or grid.scenario
        if scenario is None and self.needs_scenario:
            raise MapError(f"map {grid.name!r} has no default start/goal; give a scenario")
        self.grid = grid
        self.config = config
        self.scenario: Scenario = scenario  # type: ignore[assignment]  # None only where needs_scenario is False
        self.num_envs = num_envs
        self.autoreset = autoreset
        self.steps = np.zeros(num_envs, np.int64)
        self.rng = np.random.default_rng()
        self.env_rngs: list[np.random.Generator] | None = None
        """One generator per env (None: ``rng`` serves the batch): N envs then draw what N one-env cores seeded
        alike would (Gymnasium's ``SyncVectorEnv``); set by the vector env wrappers."""
        self.shielded = False
        """Whether ``mask`` can forbid actions (learners then act and bootstrap among the allowed ones only)."""
        self.mask = np.ones((num_envs, self.n_actions), bool)
        """The actions allowed in the current state of each env."""
        self.final_mask = self.mask
        """The actions allowed in the state each env reached in the last step (before any auto-reset)."""

    # ------------------------------------------------------------ subclass API
    def reset_envs(self, idx: NDArray[np.intp], start: tuple[float, float, float] | None = None) -> None:
        raise NotImplementedError

    def observe(self) -> NDArray[np.float32]:
        raise NotImplementedError

    def observe_rows(self, idx: NDArray[np.intp]) -> NDArray[np.float32]:
        """The observations of the envs ``idx`` only (cores with costly sensors compute just those)."""
        return self.observe()[idx]

    def observation_bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Lower and upper bounds of every observation feature."""
        raise NotImplementedError

    def step(self, actions: NDArray[np.integer]) -> StepBatch:
        raise NotImplementedError

    def turn_limits_rad(self) -> FloatArray:
        """(``action_dim``,) the largest heading change of each vessel in one step (rad): a continuous action of 1
        turns by it anticlockwise, -1 clockwise."""
        raise NotImplementedError(f"the {self.kind} task has no continuous action")

    def step_turns(self, dphi: FloatArray, masks: bool = True) -> StepBatch:
        """Advance all N episodes by the heading changes ``dphi`` (rad, (N,) or (N, vessels), within the turn
        limits): the physics of both :meth:`step` (a discrete action is a table's turn) and
        :meth:`step_continuous`. ``masks``: a shielded core computes the discrete actions' masks of the new
        states (else it leaves every action allowed: a continuous learner never reads them)."""
        raise NotImplementedError(f"the {self.kind} task has no continuous action")

    def step_continuous(self, actions: NDArray[np.floating]) -> StepBatch:
        """Advance all N episodes by continuous actions (N, ``action_dim``) in [-1, 1], each vessel's heading
        change as a fraction of its turn limit (values beyond +-1 are clipped to it; NaN is refused), as
        :meth:`shield_turns` lets them."""
        u = np.asarray(actions, np.float64)
        if u.shape != (self.num_envs, self.action_dim) or not self.action_dim:
            raise ValueError(
                f"expected continuous actions of shape ({self.num_envs}, {self.action_dim}), got {u.shape}"
            )
        if not np.isfinite(u).all():
            raise ValueError("continuous actions must be finite numbers in [-1, 1]")
        dphi = np.clip(u, -1.0, 1.0) * self.turn_limits_rad()
        dphi = self.shield_turns(dphi)
        return self.step_turns(dphi[:, 0] if self.action_dim == 1 else dphi, masks=False)

    def shield_turns(self, dphi: FloatArray) -> FloatArray:
        """The heading changes (rad, (N, ``action_dim``)) a shield lets a continuous learner make instead of
        ``dphi``: these cores have none, so ``dphi``."""
        return dphi

    def in_shape_fraction(self, path: FloatArray) -> float:
        """Fraction of the poses of a rollout ``path`` (T + 1, vessels, 3) in which the vessels keep their
        formation (1.0 for a single vessel)."""
        return 1.0

    def solves(self, success: bool, path: FloatArray) -> bool:
        """Whether a rollout that ended with ``success`` along ``path`` solves the task (goal reached
        collision-free; subclasses may ask more)."""
        return bool(success)

    def _refresh_masks(self) -> None:
        """Recompute ``mask`` after the state arrays were replaced (shielded cores)."""

    def branch(self, rows: NDArray[np.intp]) -> BatchedCore:
        """A core whose envs are copies of this one's envs ``rows``, for simulating ahead (the lookahead of
        :func:`usvnav.training.rollout.greedy_paths`); cores that cannot branch say so."""
        raise NotImplementedError(f"a lookahead needs a core that branches (the generalist's), not {self.kind!r}")

    def _branched(self, rows: NDArray[np.intp], per_env: tuple[str, ...]) -> Any:
        """A shallow copy of this core holding the envs ``rows`` (repeats allowed) of each array named in
        ``per_env`` (first axis per env), with its own masks, generator and no auto-reset: what :meth:`branch`
        returns (the map, rasters and tables are shared, not copied)."""
        rows = np.asarray(rows, np.intp)
        sim = copy.copy(self)
        sim.num_envs, sim.autoreset, sim.rng, sim.env_rngs = int(rows.size), False, np.random.default_rng(0), None
        for name in per_env:
            setattr(sim, name, getattr(self, name)[rows].copy())
        sim.final_mask = sim.mask.copy()
        return sim

    @classmethod
    def from_config(
        cls,
        config: Any,
        grid: OccupancyGrid | None,
        num_envs: int,
        scenario: Scenario | None = None,
        autoreset: bool = True,
        evaluation: bool = False,
    ) -> BatchedCore:
        """The core of task ``config`` on ``grid`` (``evaluation``: the core a trained policy is judged on)."""
        if grid is None:
            raise ValueError(f"the {cls.kind} task needs a map")
        return cls(grid, num_envs, config, scenario, autoreset)  # type: ignore[call-arg]

    # ----------------------------------------------------------------- shared
    def reset(self, seed: int | None = None) -> NDArray[np.float32]:
        """Restart all N episodes; ``seed`` reseeds the generator behind random starts."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.reset_envs(np.arange(self.num_envs))
        return self.observe()

    def poses(self, env: int) -> FloatArray:
        """(vessels, 3) poses ``(x, y, phi)`` of env ``env``."""
        return np.stack([self.x[env], self.y[env], self.phi[env]], axis=-1).reshape(-1, 3)

    def state_arrays(self) -> dict[str, NDArray[Any]]:
        """The arrays that define the N episodes' current states (for checkpoints)."""
        return {"x": self.x, "y": self.y, "phi": self.phi, "steps": self.steps}

    def load_state_arrays(self, arrays: dict[str, NDArray[Any]]) -> None:
        """Restore :meth:`state_arrays` (shapes must match); the masks are recomputed from them."""
        for name, target in self.state_arrays().items():
            value = np.asarray(arrays[name])
            if value.shape != target.shape:
                raise ValueError(f"state array {name!r} has shape {value.shape}, expected {target.shape}")
            target[...] = value
        self._refresh_masks()

    def _random(self, idx: NDArray[np.intp]) -> Any:
        """The generator behind the random draws of a restart of the envs ``idx``: the batch's own, or with
        ``env_rngs`` each env's (:class:`PerEnvRandom`)."""
        return self.rng if self.env_rngs is None else PerEnvRandom(self.env_rngs, idx)

    def _check_actions(self, actions: NDArray[np.integer]) -> NDArray[np.integer]:
        a = np.asarray(actions)
        if a.shape != (self.num_envs,):
            raise ValueError(f"expected {self.num_envs} actions, got shape {a.shape}")
        if a.dtype == np.bool_ or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"actions must be integers (indices of the {self.n_actions} actions), got {a.dtype}")
        if a.size and (a.min() < 0 or a.max() >= self.n_actions):
            raise ValueError(f"actions must be in 0..{self.n_actions - 1}")
        return a

    def _restart(self, idx: NDArray[np.intp]) -> NDArray[np.float32]:
        """Auto-reset the envs ``idx`` and return their new observations (cores that sense costly do both in one
        pass)."""
        self.reset_envs(idx)
        return self.observe_rows(idx)

    def _end_step(
        self,
        reward: FloatArray,
        success: BoolArray,
        collision: BoolArray,
        terms: dict[str, FloatArray],
        final_obs: NDArray[np.float32] | None = None,
    ) -> StepBatch:
        """Count the step, decide termination and truncation, auto-reset finished episodes (``final_obs``: the
        observation reached, if the core already has it)."""
        self.steps += 1
        terminated = success | collision
        truncated = (self.steps >= self.config.max_steps) & ~terminated
        final_obs = self.observe() if final_obs is None else final_obs
        obs = final_obs
        if self.autoreset:
            done = np.flatnonzero(terminated | truncated)
            if done.size:
                obs = final_obs.copy()
                obs[done] = self._restart(done)
        return StepBatch(
            obs, final_obs, reward, terminated, truncated, success, collision, terms, self.mask, self.final_mask
        )


class PerEnvRandom:
    """Draws for a batch of envs, each env's from its own generator and in the amounts a one-env core draws (one
    value per call): a batch of N envs restarts as N single envs seeded alike would. Only the calls the cores'
    restarts make (``choice``, ``random``, ``uniform``), each with ``size`` = the number of envs."""

    def __init__(self, gens: list[np.random.Generator], idx: NDArray[np.intp]) -> None:
        self.gens, self.idx = gens, idx

    def _each(self, size: int, draw: Any) -> NDArray[Any]:
        if size != self.idx.size:
            raise ValueError(f"a per-env draw needs one value per env ({self.idx.size}), got size {size}")
        return np.array([draw(self.gens[i]) for i in self.idx])

    def choice(self, a: NDArray[Any], size: int) -> NDArray[Any]:
        return self._each(size, lambda g: g.choice(a, size=1)[0])

    def random(self, size: int) -> FloatArray:
        return self._each(size, lambda g: g.random(1)[0])

    def uniform(self, low: float, high: float, size: int) -> FloatArray:
        return self._each(size, lambda g: g.uniform(low, high, 1)[0])
