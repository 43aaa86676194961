"""Experience replay memory (paper Algorithm 2): a preallocated numpy ring buffer, filled N transitions at a time."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray


class Batch(NamedTuple):
    """A sample of transitions. ``terminated`` marks true terminal states (goal or collision) only: a truncated
    episode is not terminal and its TD target still bootstraps."""

    obs: NDArray[np.float32]
    action: NDArray[np.int64]
    reward: NDArray[np.float32]
    next_obs: NDArray[np.float32]
    terminated: NDArray[np.float32]
    next_mask: NDArray[np.bool_] | None = None
    """Actions allowed in ``next_obs`` (a shielded environment), or None: all."""


class ReplayMemory:
    """Fixed-capacity FIFO memory of ``(s, a, r, s', terminated)``; uniform sampling with replacement."""

    def __init__(self, capacity: int, obs_dim: int, n_masked_actions: int = 0) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"replay capacity must be a positive integer, got {capacity}")
        self.capacity = capacity
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.action = np.zeros(capacity, np.int64)
        self.reward = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.next_mask = np.ones((capacity, n_masked_actions), bool) if n_masked_actions else None
        """The allowed actions of each next state when the environment is shielded (``n_masked_actions`` > 0)."""
        self.pos = 0
        self.size = 0

    def add(
        self,
        obs: NDArray[np.float32],
        action: NDArray[np.integer],
        reward: NDArray[np.floating],
        next_obs: NDArray[np.float32],
        terminated: NDArray[np.bool_],
        next_mask: NDArray[np.bool_] | None = None,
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
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay memory")
        i = rng.integers(0, self.size, batch_size)
        mask = None if self.next_mask is None else self.next_mask[i]
        return Batch(self.obs[i], self.action[i], self.reward[i], self.next_obs[i], self.terminated[i], mask)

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
            "pos_size": np.array([self.pos, self.size], np.int64),
        }

    def load_state(self, arrays: dict[str, NDArray[np.generic]]) -> None:
        pos, size = (int(v) for v in arrays["pos_size"])
        if not (0 <= size <= self.capacity and 0 <= pos < self.capacity):
            raise ValueError(f"replay checkpoint (pos {pos}, size {size}) does not fit capacity {self.capacity}")
        keys = ["obs", "next_obs", "action", "reward", "terminated"] + ([] if self.next_mask is None else ["next_mask"])
        for key in keys:
            if key not in arrays:
                raise ValueError(f"replay checkpoint has no array {key!r}")
            a = arrays[key]
            if a.shape[0] != size or a.shape[1:] != getattr(self, key).shape[1:]:
                raise ValueError(f"replay checkpoint array {key!r} has shape {a.shape}, expected ({size}, ...)")
            getattr(self, key)[:size] = a
        self.pos, self.size = pos, size
