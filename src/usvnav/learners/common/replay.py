"""Experience replay memory (paper Algorithm 2): a preallocated numpy ring buffer, filled N transitions at a time."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray


class Batch(NamedTuple):
    """A sample of transitions. ``terminated`` marks true terminal states (goal or collision) only: a truncated
    episode is not terminal and its TD target still bootstraps."""

    obs: NDArray[np.float32]
    action: NDArray[Any]
    """(B,) int64 action indices, or (B, action_dim) float32 continuous actions (the memory's dtype)."""
    reward: NDArray[np.float32]
    next_obs: NDArray[np.float32]
    terminated: NDArray[np.float32]
    next_mask: NDArray[np.bool_] | None = None
    """Actions allowed in ``next_obs`` (a shielded environment), or None: all."""
    discount: NDArray[np.float32] | None = None
    """Per-transition bootstrap discount ``gamma^k`` of an n-step memory, or None: gamma."""


class ReplayMemory:
    """Fixed-capacity FIFO memory of ``(s, a, r, s', terminated)``; uniform sampling with replacement. Actions are
    indices (``action_dim`` 0, DQN) or vectors of ``action_dim`` floats (continuous learners, SAC)."""

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        n_masked_actions: int = 0,
        n_step: int = 1,
        gamma: float = 0.9,
        num_envs: int = 1,
        action_dim: int = 0,
    ) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"replay capacity must be a positive integer, got {capacity}")
        self.capacity = capacity
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        if isinstance(action_dim, bool) or not isinstance(action_dim, int) or action_dim < 0:
            raise ValueError(f"action_dim must be a non-negative integer, got {action_dim!r}")
        act_shape, act_dtype = ((action_dim,), np.float32) if action_dim else ((), np.int64)
        self.action = np.zeros((capacity, *act_shape), act_dtype)
        self.reward = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.next_mask = np.ones((capacity, n_masked_actions), bool) if n_masked_actions else None
        """The allowed actions of each next state when the environment is shielded (``n_masked_actions`` > 0)."""
        if isinstance(n_step, bool) or not isinstance(n_step, int) or n_step < 1:
            raise ValueError(f"n_step must be a positive integer, got {n_step}")
        self.n_step, self.gamma = n_step, float(gamma)
        self.discount = np.zeros(capacity, np.float32) if n_step > 1 else None
        # n-step front end: per env, the last (up to n) transitions still collecting rewards, oldest first.
        self._p_obs = np.zeros((num_envs, n_step, obs_dim), np.float32)
        self._p_act = np.zeros((num_envs, n_step, *act_shape), act_dtype)
        self._p_ret = np.zeros((num_envs, n_step), np.float64)
        self._p_age = np.zeros((num_envs, n_step), np.int64)
        self._p_count = np.zeros(num_envs, np.int64)
        self.pos = 0
        self.size = 0

    def add(
        self,
        obs: NDArray[np.float32],
        action: NDArray[Any],
        reward: NDArray[np.floating],
        next_obs: NDArray[np.float32],
        terminated: NDArray[np.bool_],
        next_mask: NDArray[np.bool_] | None = None,
        discount: NDArray[np.floating] | None = None,
    ) -> None:
        """Append a batch of N transitions (wrapping around, oldest overwritten first)."""
        n = len(action)
        keep = slice(max(n - self.capacity, 0), n)  # only the newest `capacity` transitions can be kept
        n = min(n, self.capacity)
        obs, action, reward, next_obs, terminated = (
            obs[keep],
            action[keep],
            reward[keep],
            next_obs[keep],
            terminated[keep],
        )
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx] = obs
        self.action[idx] = action
        self.reward[idx] = reward
        self.next_obs[idx] = next_obs
        self.terminated[idx] = terminated
        if self.next_mask is not None:
            if next_mask is None:
                raise ValueError("this replay memory stores the next states' action masks; pass next_mask")
            self.next_mask[idx] = next_mask[keep]
        if self.discount is not None:
            if discount is None:
                raise ValueError("this n-step replay memory stores per-transition discounts; pass discount")
            self.discount[idx] = discount[keep]
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay memory")
        i = rng.integers(0, self.size, batch_size)
        mask = None if self.next_mask is None else self.next_mask[i]
        disc = None if self.discount is None else self.discount[i]
        return Batch(self.obs[i], self.action[i], self.reward[i], self.next_obs[i], self.terminated[i], mask, disc)

    def add_step(
        self,
        obs: NDArray[np.float32],
        action: NDArray[np.integer] | NDArray[np.floating],
        reward: NDArray[np.floating],
        next_obs: NDArray[np.float32],
        terminated: NDArray[np.bool_],
        truncated: NDArray[np.bool_],
        next_mask: NDArray[np.bool_] | None = None,
    ) -> None:
        """One vector env step of N envs. With ``n_step`` 1 the transitions go straight in; otherwise each env's
        transition waits until it has collected ``n`` rewards, ``R = sum_k gamma^k r_{t+k}``, and is then stored
        with the state ``n`` steps on and discount ``gamma^n``; when an episode ends, every waiting transition of
        that env is stored with what it has (terminated: no bootstrap; truncated: ``gamma^k`` from the final
        state)."""
        if self.n_step == 1:
            self.add(obs, action, reward, next_obs, terminated, next_mask)
            return
        n_env, n = self._p_act.shape[:2]
        rows = np.arange(n_env)
        slot = self._p_count
        self._p_obs[rows, slot], self._p_act[rows, slot] = obs, action
        self._p_ret[rows, slot], self._p_age[rows, slot] = 0.0, 0
        self._p_count += 1
        valid = np.arange(n)[None, :] < self._p_count[:, None]
        self._p_ret += np.where(valid, self.gamma**self._p_age * np.asarray(reward, np.float64)[:, None], 0.0)
        self._p_age += valid
        done = np.asarray(terminated | truncated)
        emit = valid & ((self._p_age >= n) | done[:, None])
        env, k = np.nonzero(emit)
        if env.size:
            self.add(
                self._p_obs[env, k],
                self._p_act[env, k],
                self._p_ret[env, k].astype(np.float32),
                next_obs[env],
                np.asarray(terminated)[env],
                None if next_mask is None else next_mask[env],
                (self.gamma ** self._p_age[env, k]).astype(np.float32),
            )
        full = ~done & emit[:, 0]  # the oldest left after n rewards: shift the rest down one slot
        for arr in (self._p_obs, self._p_act, self._p_ret, self._p_age):
            arr[full, :-1] = arr[full, 1:]
        self._p_count[full] -= 1
        self._p_count[done] = 0

    def state(self) -> dict[str, NDArray[np.generic]]:
        """Arrays for a checkpoint (only the filled part)."""
        n = self.size
        return {
            "obs": self.obs[:n],
            "next_obs": self.next_obs[:n],
            "action": self.action[:n],
            "reward": self.reward[:n],
            "terminated": self.terminated[:n],
            **({} if self.next_mask is None else {"next_mask": self.next_mask[:n]}),
            **(
                {}
                if self.discount is None
                else {
                    "discount": self.discount[:n],
                    "nstep_obs": self._p_obs,
                    "nstep_act": self._p_act,
                    "nstep_ret": self._p_ret,
                    "nstep_age": self._p_age,
                    "nstep_count": self._p_count,
                }
            ),
            "pos_size": np.array([self.pos, self.size], np.int64),
        }

    def load_state(self, arrays: dict[str, NDArray[np.generic]]) -> None:
        pos, size = (int(v) for v in arrays["pos_size"])
        if not (0 <= size <= self.capacity and 0 <= pos < self.capacity):
            raise ValueError(f"replay checkpoint (pos {pos}, size {size}) does not fit capacity {self.capacity}")
        keys = ["obs", "next_obs", "action", "reward", "terminated"] + ([] if self.next_mask is None else ["next_mask"])
        keys += [] if self.discount is None else ["discount"]
        for key in keys:
            if key not in arrays:
                raise ValueError(f"replay checkpoint has no array {key!r}")
            a = arrays[key]
            if a.shape[0] != size or a.shape[1:] != getattr(self, key).shape[1:]:
                raise ValueError(f"replay checkpoint array {key!r} has shape {a.shape}, expected ({size}, ...)")
            getattr(self, key)[:size] = a
        if self.discount is not None:  # the n-step front end's waiting transitions
            for key, arr in (
                ("nstep_obs", self._p_obs),
                ("nstep_act", self._p_act),
                ("nstep_ret", self._p_ret),
                ("nstep_age", self._p_age),
                ("nstep_count", self._p_count),
            ):
                if key not in arrays or arrays[key].shape != arr.shape:
                    raise ValueError(f"replay checkpoint array {key!r} is missing or has the wrong shape")
                arr[...] = arrays[key]
        self.pos, self.size = pos, size
