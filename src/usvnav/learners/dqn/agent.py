"""DQN (Mnih et al. 2015) as the paper's Algorithm 2: online and target networks of one shape, experience replay,
target copied every C updates, fixed epsilon-greedy exploration, RMSProp on the squared TD error.

Knows arrays and spaces only, never maps or environments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from usvnav.learners.common.network import MLP, joint_values, masked_argmax
from usvnav.learners.common.replay import Batch
from usvnav.validate import check_literals

F32 = NDArray[np.float32]


@dataclass(frozen=True)
class DQNConfig:
    """Hyperparameters of the learner: usvnav's defaults (those of ``usvnav train single``: the paper's Table 1
    network for 50 px/step, its gamma and batch, with Double DQN, lr 0.01 and the target copied every 500 updates);
    the paper's own values are the presets of :mod:`usvnav.training.presets`."""

    hidden: tuple[int, int] = (8, 13)
    """Sizes of the two hidden ReLU layers."""
    lr: float = 1e-2
    """Learning rate of the optimiser (``optimizer``: RMSProp, or Adam for the generalist)."""
    gamma: float = 0.9
    """Discount factor."""
    batch_size: int = 64
    """Transitions per gradient update."""
    target_update: int = 500
    """C: copy the online network into the target network every C gradient updates."""
    double_dqn: bool = True
    """Double DQN target (van Hasselt et al. 2016): the online network picks a', the target network values it
    (off: the paper's target)."""
    loss: Literal["mse", "huber"] = "mse"
    """"mse" = squared TD error (the paper); "huber" = smooth L1 with delta 1 (what Stable-Baselines3 uses)."""
    max_grad_norm: float | None = None
    """Clip the gradient's global L2 norm to this value (None: no clipping, as in the paper)."""
    rms_alpha: float = 0.99
    """RMSProp smoothing constant (PyTorch's default)."""
    rms_eps: float = 1e-8
    """RMSProp denominator epsilon (PyTorch's default)."""
    backend: Literal["numpy", "torch"] = "numpy"
    """"numpy": the paper's tiny MLPs with a hand-derived backward pass (fastest at that size); "torch": PyTorch
    networks (:mod:`usvnav.learners.dqn.torch_agent`) for larger ones, on the run's ``device``."""
    dueling: bool = False
    """Dueling head ``Q = V + A - mean(A)`` (Wang et al. 2016; torch backend only)."""
    optimizer: Literal["rmsprop", "adam"] = "rmsprop"
    """The optimiser: RMSProp as in the paper, or Adam (torch backend only)."""
    factored: int = field(default=0, metadata={"const": 3})
    """0: one output per joint action (the paper). k > 0: the joint action is k per-vessel actions of equal size
    (a formation: 3 vessels x 3 turns, index ``9 a0 + 3 a1 + a2``) and the network has one output per vessel
    action, ``Q(s, a) = sum_i Q_i(s, a_i)`` (value decomposition, Sunehag et al. 2018, as in action-branching
    networks): 9 outputs instead of 27, and each vessel learns its own collision avoidance, which the stacked
    per-vessel obstacle penalty of the formation MDP already rewards separately. On the command line a switch,
    ``--factored``, for the formation's 3 vessels."""

    def __post_init__(self) -> None:
        if len(self.hidden) != 2 or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in self.hidden):
            raise ValueError(f"hidden must be two positive integers, got {self.hidden}")
        if not _number(self.lr) or not (math.isfinite(self.lr) and 0 < self.lr <= 1):
            raise ValueError(f"lr must be a step size in (0, 1], got {self.lr}")
        for name in ("gamma", "rms_alpha"):
            v = getattr(self, name)
            if not _number(v) or not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be a number in [0, 1], got {v}")
        for name in ("batch_size", "target_update"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v}")
        check_literals(self)
        if self.max_grad_norm is not None and not (math.isfinite(self.max_grad_norm) and self.max_grad_norm > 0):
            raise ValueError(f"max_grad_norm must be positive or None, got {self.max_grad_norm}")
        if isinstance(self.factored, bool) or not isinstance(self.factored, int) or self.factored < 0:
            raise ValueError(f"factored must be a non-negative integer, got {self.factored!r}")
        if not (math.isfinite(self.rms_eps) and self.rms_eps > 0):
            raise ValueError(f"rms_eps must be positive, got {self.rms_eps}")
        if self.backend == "numpy" and (self.dueling or self.optimizer != "rmsprop"):
            raise ValueError("the numpy learner has no dueling head and uses RMSProp; choose backend 'torch'")


def _number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def td_target(
    reward: F32,
    terminated: F32,
    gamma: float,
    next_q_target: F32,
    next_q_online: F32 | None = None,
    next_mask: NDArray[np.bool_] | None = None,
    discount: F32 | None = None,
) -> F32:
    """y = r on termination, else r + gamma * Q_target(s', a*), with a* = argmax Q_target (DQN) or argmax
    Q_online (Double DQN, when ``next_q_online`` is given), over the actions ``next_mask`` allows in s' (all when
    None). ``discount`` replaces gamma per transition (n-step returns: gamma^k). Truncated transitions are not
    terminated."""
    if next_mask is not None:
        next_q_target = np.where(next_mask, next_q_target, -np.inf)
        if next_q_online is not None:
            next_q_online = np.where(next_mask, next_q_online, -np.inf)
    if next_q_online is None:
        next_v = next_q_target.max(axis=1)
    else:
        a_star = next_q_online.argmax(axis=1)
        next_v = next_q_target[np.arange(a_star.size), a_star]
    g = gamma if discount is None else discount
    y: F32 = (reward + g * (1.0 - terminated) * next_v).astype(np.float32)
    return y


def epsilon_greedy(
    greedy: NDArray[np.int64],
    n_actions: int,
    epsilon: float,
    rng: np.random.Generator,
    mask: NDArray[np.bool_] | None = None,
) -> NDArray[np.int64]:
    """The greedy actions, each replaced with probability epsilon by a uniform draw among the allowed ones."""
    actions = greedy
    explore = rng.random(actions.size) < epsilon
    n = int(explore.sum())
    if n:
        if mask is None:
            actions[explore] = rng.integers(0, n_actions, n)
        else:  # uniform over each row's allowed actions
            scores = rng.random((n, n_actions))
            scores[~mask[explore]] = -1.0
            actions[explore] = scores.argmax(axis=1)
    return actions


class DQNAgent:
    """Online/target Q-networks and their RMSProp optimiser, all in flat float32 buffers."""

    continuous: ClassVar[bool] = False

    def __init__(self, obs_dim: int, n_actions: int, config: DQNConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.obs_dim = int(obs_dim)
        self.n_actions = int(n_actions)
        self.branch = 0
        n_out = self.n_actions
        if config.factored:
            k = config.factored
            self.branch = round(self.n_actions ** (1.0 / k))
            if self.branch**k != self.n_actions:
                raise ValueError(f"{self.n_actions} joint actions are not {k} equal per-vessel choices")
            n_out = k * self.branch
        sizes = (self.obs_dim, config.hidden[0], config.hidden[1], n_out)
        self.online = MLP(sizes, rng)
        self.target = MLP(sizes)
        self.target.copy_from(self.online)
        self._grad_flat = np.zeros_like(self.online.flat)
        self._grads = self.online.views_of(self._grad_flat)
        self.square_avg = np.zeros_like(self.online.flat)
        self.updates = 0

    # --------------------------------------------------------------- acting
    def greedy(self, obs: F32, mask: NDArray[np.bool_] | None = None) -> NDArray[np.int64]:
        """argmax_a Q(s, a) for a batch of observations, over the allowed actions ``mask`` (all when None)."""
        return masked_argmax(self._joint(self.online.forward(np.asarray(obs, np.float32))), mask)

    def q_values(self, obs: F32) -> F32:
        """Q(s, a) of every joint action, (B, n_actions)."""
        return self._joint(self.online.forward(np.asarray(obs, np.float32)))

    def _joint(self, out: F32) -> F32:
        """Network outputs -> joint-action values (the identity unless factored: ``sum_i Q_i(s, a_i)``)."""
        return joint_values(out, self.branch, self.n_actions) if self.branch else out

    def _joint_grad(self, dq: F32) -> F32:
        """dL/d(network outputs) from dL/dQ(s, a) of the joint actions (the adjoint of :meth:`_joint`)."""
        if not self.branch:
            return dq
        b, k = self.branch, self.config.factored
        d = dq.reshape((dq.shape[0],) + (b,) * k)
        axes = tuple(range(1, k + 1))
        return np.concatenate([d.sum(axis=tuple(a for a in axes if a != 1 + i)) for i in range(k)], axis=1)

    def act(
        self, obs: F32, epsilon: float, rng: np.random.Generator, mask: NDArray[np.bool_] | None = None
    ) -> NDArray[np.int64]:
        """Epsilon-greedy, batched: a random action with probability epsilon, else greedy (the paper's
        eq. 21 prints the two cases the other way round); both among the allowed actions ``mask``."""
        return epsilon_greedy(self.greedy(obs, mask), self.n_actions, epsilon, rng, mask)

    # -------------------------------------------------------------- learning
    def update(self, batch: Batch) -> float:
        """One gradient step on a batch; syncs the target network every C updates. Returns the loss."""
        cfg = self.config
        next_q_t = self._joint(self.target.forward(batch.next_obs))
        next_q_o = self._joint(self.online.forward(batch.next_obs)) if cfg.double_dqn else None
        y = td_target(batch.reward, batch.terminated, cfg.gamma, next_q_t, next_q_o, batch.next_mask, batch.discount)
        out, cache = self.online.forward_cached(batch.obs)
        q = self._joint(out)
        rows = np.arange(y.size)
        delta = q[rows, batch.action] - y
        if cfg.loss == "mse":
            loss = float(np.mean(delta * delta))
            g = (2.0 / y.size) * delta
        else:
            a = np.abs(delta)
            loss = float(np.mean(np.where(a < 1.0, 0.5 * delta * delta, a - 0.5)))
            g = np.clip(delta, -1.0, 1.0) / y.size
        dq = np.zeros_like(q)
        dq[rows, batch.action] = g
        self.online.backward(cache, np.ascontiguousarray(self._joint_grad(dq), np.float32), self._grads)
        grad = self._grad_flat
        if cfg.max_grad_norm is not None:
            norm = float(np.sqrt(np.dot(grad, grad)))
            coef = cfg.max_grad_norm / (norm + 1e-6)
            if coef < 1.0:
                grad *= coef
        # RMSProp exactly as torch.optim.RMSprop (no momentum, not centred).
        sa = self.square_avg
        sa *= cfg.rms_alpha
        sa += (1.0 - cfg.rms_alpha) * grad * grad
        self.online.flat -= cfg.lr * grad / (np.sqrt(sa) + cfg.rms_eps)
        self.updates += 1
        if self.updates % cfg.target_update == 0:
            self.sync_target()
        return loss

    def sync_target(self) -> None:
        """theta^- <- theta."""
        self.target.copy_from(self.online)

    # ---------------------------------------------------------- checkpoints
    def tensors(self) -> dict[str, NDArray[np.float32]]:
        """Everything needed to resume learning: both networks and the optimiser state."""
        out = self.online.state_dict("online.")
        out.update(self.target.state_dict("target."))
        out["optim.square_avg"] = self.square_avg.copy()
        out["optim.updates"] = np.array([self.updates], np.int64)  # type: ignore[dict-item]
        return out

    def load_tensors(self, tensors: dict[str, NDArray[np.generic]]) -> None:
        """Restore :meth:`tensors` (shapes must match this agent's)."""
        self.online.load_state_dict(tensors, "online.")  # type: ignore[arg-type]
        self.target.load_state_dict(tensors, "target.")  # type: ignore[arg-type]
        sa = np.asarray(tensors["optim.square_avg"])
        if sa.shape != self.square_avg.shape:
            raise ValueError(f"optimiser state has shape {sa.shape}, the network needs {self.square_avg.shape}")
        self.square_avg[...] = sa
        self.updates = int(np.asarray(tensors["optim.updates"])[0])
