"""The seam between the training loop and a learner (:class:`Learner`), and a trained network for acting alone
(:class:`Policy`: numpy only, no torch, what planning with a shipped or trained policy needs)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from usvnav.learners.common.network import MLP, joint_values, masked_argmax, relu_mlp
from usvnav.learners.common.replay import Batch

F32 = NDArray[np.float32]
PolicyHead = Literal["mlp", "trunk", "dueling", "gaussian"]
"""How a policy file names its layers: ``mlp`` the numpy learner's ``nn.Sequential`` (``0``, ``2``, ``4``; with
``branches`` a factored head), ``trunk`` / ``dueling`` the torch learner's Q-network (``trunk.0``, ``trunk.2``,
``advantage``, and ``value`` when dueling), ``gaussian`` SAC's actor (``trunk.0``, ``trunk.2``, ``head``)."""


class Network(Protocol):
    """A learner's online network as the policy files see it: tensors named as torch's ``state_dict``."""

    sizes: tuple[int, ...]

    def state_dict(self, prefix: str = "") -> dict[str, F32]: ...

    def load_state_dict(self, tensors: dict[str, NDArray[Any]], prefix: str = "") -> None: ...


class Actor(Protocol):
    """What a greedy rollout drives: a :class:`Learner` or a loaded :class:`Policy`."""

    @property
    def continuous(self) -> bool:
        """Actions are (N, action_dim) vectors in [-1, 1], else action indices."""
        ...

    def greedy(self, obs: F32, mask: NDArray[np.bool_] | None = None) -> NDArray[Any]:
        """The deterministic action for each observation (among the allowed ones of ``mask``)."""
        ...


class Learner(Protocol):
    """What the training loop, the checkpoints and the policy files drive: DQN (numpy or torch) and SAC alike.

    ``continuous`` is declared by the type: a continuous learner acts with (N, action_dim) vectors in [-1, 1]
    (the core's :meth:`~usvnav.envs.core.BatchedCore.step_continuous`), a discrete one with action indices."""

    continuous: ClassVar[bool]
    obs_dim: int
    n_actions: int
    """Width of the policy's output (discrete: the actions; continuous: the action's dimensions)."""
    updates: int
    online: Network

    def greedy(self, obs: F32, mask: NDArray[np.bool_] | None = None) -> NDArray[Any]:
        """The policy's deterministic action for each observation (among the allowed ones of ``mask``)."""
        ...

    def act(
        self, obs: F32, epsilon: float, rng: np.random.Generator, mask: NDArray[np.bool_] | None = None
    ) -> NDArray[Any]:
        """Exploring actions for each observation: epsilon-greedy (DQN) or drawn from the policy (SAC, which
        ignores ``epsilon`` and ``mask``)."""
        ...

    def update(self, batch: Batch) -> float:
        """One gradient step on a replay batch; the loss."""
        ...

    def sync_target(self) -> None: ...

    def tensors(self) -> dict[str, NDArray[Any]]:
        """Everything to resume, as numpy arrays (safetensors-ready)."""
        ...

    def load_tensors(self, tensors: dict[str, NDArray[Any]]) -> None: ...


_LAYERS: dict[str, tuple[str, ...]] = {
    "mlp": ("0", "2", "4"),
    "trunk": ("trunk.0", "trunk.2", "advantage"),
    "dueling": ("trunk.0", "trunk.2", "advantage", "value"),
    "gaussian": ("trunk.0", "trunk.2", "head"),
}


class Policy:
    """A trained policy for acting only: the greedy action of a DQN (plain, dueling or factored Q-network) or
    SAC's deterministic action ``tanh(mean)``, computed in numpy from the tensors of a ``policy.safetensors``.

    ``predict(obs, mask)`` follows Stable-Baselines3 (``(actions, None)``); ``greedy`` is the batched form the
    rollouts call. Load one with :func:`usvnav.load_policy` (the shipped generalist, or any run directory)."""

    def __init__(
        self,
        head: PolicyHead,
        tensors: Mapping[str, NDArray[Any]],
        n_actions: int,
        branches: int = 0,
        action_dim: int = 0,
    ) -> None:
        self.head: PolicyHead = head
        self.continuous = head == "gaussian"
        self.n_actions = int(n_actions)
        self.action_dim = int(action_dim)
        self._branches = int(branches)
        missing = sorted(set(_LAYERS[head]) - {k.rsplit(".", 1)[0] for k in tensors})
        if missing:
            raise ValueError(f"a {head} policy needs the layers {', '.join(_LAYERS[head])}: no {', '.join(missing)}")
        self.config: Any = None
        """The run's :class:`usvnav.training.config.TrainConfig` when loaded from a run directory (None: built
        from tensors alone)."""
        self.source: str | None = None
        """The run directory it was loaded from."""
        if head == "mlp":
            w = [np.asarray(tensors[f"{k}.weight"]) for k in ("0", "2", "4")]
            self._mlp = MLP((w[0].shape[1], w[0].shape[0], w[1].shape[0], w[2].shape[0]))
            self._mlp.load_state_dict({k: np.asarray(v) for k, v in tensors.items()})
            self.obs_dim = w[0].shape[1]
            return
        names = _LAYERS[head][:3]
        # (in, out) views of the (out, in) tensors, as the torch-trained learners' numpy acting reads them
        self._params = [
            a for k in names for a in (np.asarray(tensors[f"{k}.weight"]).T, np.asarray(tensors[f"{k}.bias"]))
        ]
        self._value = (
            (np.asarray(tensors["value.weight"]).T, np.asarray(tensors["value.bias"])) if head == "dueling" else None
        )
        self.obs_dim = self._params[0].shape[0]

    @property
    def sizes(self) -> tuple[int, ...]:
        """Input, hidden and output widths of the network."""
        if self.head == "mlp":
            return self._mlp.sizes
        return (self.obs_dim, self._params[0].shape[1], self._params[2].shape[1], self._params[4].shape[1])

    def q_values(self, obs: F32) -> F32:
        """Q(s, a) of every action for a batch of observations, (B, n_actions) (a discrete policy)."""
        x = np.asarray(obs, np.float32)
        if self.head == "gaussian":
            raise TypeError("a continuous (SAC) policy has no action values")
        if self.head == "mlp":
            out = self._mlp.forward(x)
            return joint_values(out, self._branches, self.n_actions) if self._branches else out
        w1, b1, w2, b2, wa, ba = self._params
        h = np.maximum(np.maximum(x @ w1 + b1, 0.0) @ w2 + b2, 0.0)
        a: F32 = h @ wa + ba
        if self._value is None:
            return a
        q: F32 = (h @ self._value[0] + self._value[1]) + a - a.mean(axis=1, keepdims=True)  # torch's order
        return q

    def greedy(self, obs: F32, mask: NDArray[np.bool_] | None = None) -> NDArray[Any]:
        """The deterministic action for each observation: argmax of Q among the allowed actions ``mask`` (all
        when None), or SAC's ``tanh(mean)`` (``mask`` ignored), batched."""
        x = np.asarray(obs, np.float32)
        if self.head == "gaussian":
            actions: F32 = np.tanh(relu_mlp(self._params, x)[:, : self.action_dim])
            return actions
        return masked_argmax(self.q_values(x), mask)

    def predict(
        self, obs: NDArray[Any], mask: NDArray[np.bool_] | None = None, deterministic: bool = True
    ) -> tuple[NDArray[Any], None]:
        """Stable-Baselines3's ``predict``: the action for one observation (1-D) or a batch (2-D), and no
        recurrent state. Only the deterministic policy is kept in a policy file (``deterministic=False`` is an
        error)."""
        if not deterministic:
            raise ValueError("a policy file keeps the greedy policy only: predict(..., deterministic=True)")
        x = np.asarray(obs, np.float32)
        single = x.ndim == 1
        if x.ndim not in (1, 2) or x.shape[-1] != self.obs_dim:
            raise ValueError(f"the policy takes observations of {self.obs_dim} features, got shape {x.shape}")
        m = None if mask is None else np.asarray(mask, bool)
        if m is not None and not self.continuous and not np.all(m.reshape(-1, m.shape[-1]).any(axis=-1)):
            raise ValueError("a mask allows no action for some observation")
        actions = self.greedy(x[None] if single else x, None if m is None else (m[None] if single else m))
        return (actions[0] if single else actions), None
