"""Soft Actor-Critic (Haarnoja et al. 2018, "SAC: Algorithms and Applications"): a tanh-squashed Gaussian actor,
twin critics with Polyak-averaged targets, and the entropy temperature tuned towards a target entropy.

Continuous actions are vectors in [-1, 1]^d (the cores scale them to each vessel's turn limit,
:meth:`usvnav.envs.core.BatchedCore.step_continuous`). Knows arrays and spaces only, never maps.

Why it is fast on a CPU at these sizes: the two critics are one module whose layers hold both critics' weights
(``(2, in, out)``, one batched matmul per layer for both), one optimiser step updates them, the target update is a
single fused ``_foreach_lerp_`` over all parameters, the actor's loss reads the critics without building their
gradients, and nothing synchronises on a Python float per update except the loss the caller asks for. Exploration
noise is drawn from the caller's numpy generator (as the DQN agents draw epsilon), so a run is reproducible from
its seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from usvnav.dqn.replay import Batch
from usvnav.dqn.torch_agent import (
    NetworkView,
    batch_tensors,
    check_device,
    load_optimiser_tensors,
    optimiser_tensors,
)
from usvnav.validate import positive_int

F32 = NDArray[np.float32]
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
"""Bounds of the actor's log standard deviation (of the Gaussian before the tanh)."""
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
_ADAM: dict[str, Any] = {"fused": True} if tuple(int(v) for v in torch.__version__.split(".")[:2]) >= (2, 4) else {}
"""Adam as one fused kernel over all of an optimiser's parameters (CPU and CUDA since torch 2.4; the
per-parameter loop before): a third of the loop's cost at these sizes."""


@dataclass(frozen=True)
class SACConfig:
    """Hyperparameters of the SAC learner (``--algo sac``). Names carry ``sac_`` where the DQN learner has a
    setting of the same meaning, so every setting keeps one name on the command line."""

    sac_hidden: tuple[int, int] = (64, 64)
    """Sizes of the two hidden ReLU layers of the actor and of each critic."""
    sac_lr: float = 1e-3
    """Adam learning rate of the actor, the critics and the temperature."""
    sac_gamma: float = 0.9
    """Discount factor: 0.9 as the paper's DQN, which the rewards' scale assumes (with 0.97 or 0.99 the summed
    distance penalties outweigh a collision, and runs learned to collide at once; docs/results/sac.md)."""
    sac_batch_size: int = 256
    """Transitions per gradient update."""
    tau: float = 0.005
    """Polyak factor of the target critics: ``target <- (1 - tau) target + tau online`` after every update."""
    init_alpha: float = 0.2
    """The entropy temperature at the start."""
    autotune_alpha: bool = True
    """Tune the temperature so that the policy's entropy approaches ``target_entropy`` (else it stays fixed)."""
    target_entropy: float | None = None
    """Target entropy (nats) of the tuned temperature; None: minus the action's dimension (the SAC paper's)."""

    def __post_init__(self) -> None:
        h = self.sac_hidden
        if len(h) != 2 or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in h):
            raise ValueError(f"sac_hidden must be two positive integers, got {h}")
        for name, lo in (("sac_lr", 0.0), ("tau", 0.0), ("sac_gamma", None)):
            v = getattr(self, name)
            ok = isinstance(v, int | float) and not isinstance(v, bool) and (v > lo if lo is not None else v >= 0.0)
            if not (ok and v <= 1.0):
                raise ValueError(f"{name} must be a number in {'(0' if lo is not None else '[0'}, 1], got {v!r}")
        positive_int("sac_batch_size", self.sac_batch_size)
        a = self.init_alpha
        if isinstance(a, bool) or not isinstance(a, int | float) or not (math.isfinite(a) and a > 0):
            raise ValueError(f"init_alpha must be a positive number, got {a!r}")
        t = self.target_entropy
        if t is not None and (isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t)):
            raise ValueError(f"target_entropy must be a finite number or None, got {t!r}")


def squashed_log_prob(u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log density of ``a = tanh(u)``, ``u ~ N(mean, exp(log_std)^2)`` (independent per dimension), summed over the
    last axis: ``log N(u) - sum log(1 - tanh(u)^2)``, the Jacobian term in the overflow-free form
    ``2 (log 2 - u - softplus(-2 u))``."""
    gauss = -0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2.0 * math.pi)
    jacobian = 2.0 * (math.log(2.0) - u - nn.functional.softplus(-2.0 * u))
    return (gauss - jacobian).sum(dim=-1)


class Actor(nn.Module):
    """``obs -> Linear -> ReLU -> Linear -> ReLU -> (mean, log_std)`` of the Gaussian before the tanh."""

    def __init__(self, obs_dim: int, hidden: tuple[int, int], action_dim: int) -> None:
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(obs_dim, hidden[0]), nn.ReLU(), nn.Linear(hidden[0], hidden[1]), nn.ReLU())
        self.head = nn.Linear(hidden[1], 2 * action_dim)
        self.action_dim = action_dim

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.head(self.trunk(obs)).split(self.action_dim, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, obs: torch.Tensor, noise: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised actions ``tanh(mean + std * noise)`` (standard normal noise drawn here if None) and
        their log-probabilities (:func:`squashed_log_prob`, with ``(u - mean) / std`` = the noise itself)."""
        mean, log_std = self(obs)
        if noise is None:
            noise = torch.randn_like(mean)
        u = torch.addcmul(mean, log_std.exp(), noise)
        jacobian = (math.log(2.0) - u) - nn.functional.softplus(-2.0 * u)
        logp = (-0.5 * noise.square() - _HALF_LOG_2PI) - log_std - 2.0 * jacobian
        return torch.tanh(u), logp.sum(dim=-1)


class EnsembleLinear(nn.Module):
    """``k`` independent linear layers applied to ``(k, B, in)`` in one batched matmul (weights ``(k, in, out)``),
    each initialised as ``nn.Linear``."""

    def __init__(self, k: int, n_in: int, n_out: int) -> None:
        super().__init__()
        bound = 1.0 / math.sqrt(n_in)
        self.weight = nn.Parameter(torch.empty(k, n_in, n_out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(k, 1, n_out).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor, frozen: bool = False) -> torch.Tensor:
        """``frozen``: the weights enter as constants (gradients reach ``x`` only)."""
        if frozen:
            return torch.baddbmm(self.bias.detach(), x, self.weight.detach())
        return torch.baddbmm(self.bias, x, self.weight)


class TwinCritic(nn.Module):
    """Two Q-networks ``(obs, action) -> Q`` with two hidden ReLU layers each, evaluated together: (2, B)."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: tuple[int, int]) -> None:
        super().__init__()
        self.layers = nn.ModuleList(
            [
                EnsembleLinear(2, obs_dim + action_dim, hidden[0]),
                EnsembleLinear(2, *hidden),
                EnsembleLinear(2, hidden[1], 1),
            ]
        )

    def forward(self, obs: torch.Tensor, action: torch.Tensor, frozen: bool = False) -> torch.Tensor:
        """(2, B) values; ``frozen``: no gradient reaches the critics' weights (the actor's loss)."""
        h = torch.cat([obs, action], dim=-1).expand(2, -1, -1)
        h = torch.relu(self.layers[0](h, frozen))
        h = torch.relu(self.layers[1](h, frozen))
        return self.layers[2](h, frozen).squeeze(-1)


class SACAgent:
    """The actor, the twin critics and their targets, the temperature, their Adam optimisers; batched acting.

    The same interface as the DQN agents where the training loop, checkpoints and policy files meet it (``act``,
    ``greedy``, ``update``, ``tensors`` / ``load_tensors``, ``online`` = the actor, ``updates``); ``continuous``
    tells the loop to step the core with :meth:`usvnav.envs.core.BatchedCore.step_continuous`.
    """

    continuous = True

    def __init__(
        self, obs_dim: int, action_dim: int, config: SACConfig, rng: np.random.Generator, device: str = "cpu"
    ) -> None:
        positive_int("action_dim", action_dim)
        self.config = config
        self.obs_dim, self.action_dim = int(obs_dim), int(action_dim)
        self.n_actions = self.action_dim  # the policy file's output width: the actor's actions
        self.device = check_device(device)
        gen = torch.Generator().manual_seed(int(rng.integers(0, 2**62)))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(torch.randint(0, 2**62, (1,), generator=gen)))
            self.actor = Actor(self.obs_dim, config.sac_hidden, self.action_dim).to(self.device)
            self.critic = TwinCritic(self.obs_dim, self.action_dim, config.sac_hidden).to(self.device)
        self.critic_target = TwinCritic(self.obs_dim, self.action_dim, config.sac_hidden).to(self.device)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha = torch.tensor([math.log(config.init_alpha)], device=self.device, requires_grad=True)
        self.target_entropy = float(-self.action_dim if config.target_entropy is None else config.target_entropy)
        # One Adam over every parameter: the three losses are summed into one backward pass (their parameter sets
        # are disjoint: the actor's loss reads frozen critics, the critics' targets are constants), so one fused
        # optimiser step serves the actor, the critics and the temperature.
        params = [*self.actor.parameters(), *self.critic.parameters(), self.log_alpha]
        self.optim = torch.optim.Adam(params, lr=config.sac_lr, **_ADAM)
        self._critic_params: list[torch.Tensor] = list(self.critic.parameters())
        self._target_params: list[torch.Tensor] = list(self.critic_target.parameters())
        self.online = NetworkView(self.actor, (self.obs_dim, *config.sac_hidden, 2 * self.action_dim), self.device)
        # the stochastic actor's noise comes from a torch generator seeded from the agent's numpy generator
        self._noise = torch.Generator(device=self.device).manual_seed(int(rng.integers(0, 2**62)))
        self.updates = 0

    @property
    def alpha(self) -> float:
        """The entropy temperature now."""
        return float(self.log_alpha.detach().exp())

    # --------------------------------------------------------------- acting
    @torch.no_grad()
    def greedy(self, obs: F32, mask: NDArray[np.bool_] | None = None) -> F32:
        """The deterministic action ``tanh(mean)`` for each observation, (N, action_dim) in [-1, 1] (``mask`` is
        the discrete shield's and is ignored)."""
        mean, _ = self.actor(torch.as_tensor(np.asarray(obs, np.float32), device=self.device))
        actions: F32 = torch.tanh(mean).cpu().numpy()
        return actions

    @torch.no_grad()
    def act(self, obs: F32, rng: np.random.Generator) -> F32:
        """Actions drawn from the policy for each observation (the exploration of training), batched; the noise
        is the caller's generator's."""
        noise = torch.as_tensor(rng.standard_normal((len(obs), self.action_dim)).astype(np.float32), device=self.device)
        a, _ = self.actor.sample(torch.as_tensor(np.asarray(obs, np.float32), device=self.device), noise)
        actions: F32 = a.cpu().numpy()
        return actions

    # -------------------------------------------------------------- learning
    def update(self, batch: Batch) -> float:
        """One gradient step of the critics, the actor and the temperature on a batch; then the Polyak update
        of the target critics. Returns the critics' loss."""
        cfg = self.config
        obs, action, reward, next_obs, not_done, gamma = batch_tensors(batch, self.device, cfg.sac_gamma)
        alpha = self.log_alpha.detach().exp()
        n = obs.shape[0]
        with torch.no_grad():
            next_action, next_logp = self.actor.sample(next_obs, self._randn(n))
            next_q = self.critic_target(next_obs, next_action).min(dim=0).values - alpha * next_logp
            y = reward + gamma * not_done * next_q
        pi, logp = self.actor.sample(obs, self._randn(n))
        q = self.critic(obs, action)  # (2, B)
        critic_loss = 0.5 * ((q - y) ** 2).mean(dim=1).sum()
        actor_loss = (alpha * logp - self.critic(obs, pi, frozen=True).min(dim=0).values).mean()
        loss = critic_loss + actor_loss
        if cfg.autotune_alpha:
            loss = loss + self.alpha_loss(logp.detach())
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        self.optim.step()
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, cfg.tau)
        self.updates += 1
        return float(critic_loss.detach())

    def alpha_loss(self, logp: torch.Tensor) -> torch.Tensor:
        """The temperature's loss ``-log_alpha (log pi + target_entropy)``: its gradient raises the temperature
        while the policy's entropy ``-log pi`` is below the target, and lowers it above."""
        return -(self.log_alpha * (logp + self.target_entropy)).mean()

    def _randn(self, n: int) -> torch.Tensor:
        return torch.randn((n, self.action_dim), generator=self._noise, device=self.device)

    def sync_target(self) -> None:
        """Copy the critics into their targets (a policy loaded with ``--init-from`` starts its targets equal)."""
        self.critic_target.load_state_dict(self.critic.state_dict())

    # ---------------------------------------------------------- checkpoints
    def tensors(self) -> dict[str, NDArray[Any]]:
        """Every network, the temperature, the optimisers' states and the noise generator, as numpy arrays
        (safetensors-ready; no pickle)."""
        out: dict[str, NDArray[Any]] = {}
        out.update(self.online.state_dict("online."))
        for name, net in (("critic", self.critic), ("critic_target", self.critic_target)):
            out.update({f"{name}.{k}": v.detach().cpu().numpy().copy() for k, v in net.state_dict().items()})
        out["log_alpha"] = self.log_alpha.detach().cpu().numpy().copy()
        out.update(optimiser_tensors(self.optim, "optim."))
        out["noise_state"] = self._noise.get_state().numpy().copy()
        out["optim.updates"] = np.array([self.updates], np.int64)
        return out

    def load_tensors(self, tensors: dict[str, NDArray[Any]]) -> None:
        self.online.load_state_dict(tensors, "online.")
        for name, net in (("critic", self.critic), ("critic_target", self.critic_target)):
            net.load_state_dict({k: torch.as_tensor(np.asarray(tensors[f"{name}.{k}"])) for k in net.state_dict()})
        with torch.no_grad():
            self.log_alpha.copy_(torch.as_tensor(np.asarray(tensors["log_alpha"])))
        load_optimiser_tensors(self.optim, tensors, "optim.", self.device)
        self._noise.set_state(torch.as_tensor(np.asarray(tensors["noise_state"])))
        self.updates = int(np.asarray(tensors["optim.updates"])[0])
