"""Soft Actor-Critic (Haarnoja et al. 2018, "SAC: Algorithms and Applications"): a tanh-squashed Gaussian actor,
twin critics with Polyak-averaged targets, and the entropy temperature tuned towards a target entropy.

Continuous actions are vectors in [-1, 1]^d (the cores scale them to each vessel's turn limit,
:meth:`usvnav.envs.core.BatchedCore.step_continuous`). Knows arrays and spaces only, never maps.

Why it is fast on a CPU at these sizes: the two critics are one module whose layers hold both critics' weights
(``(2, in, out)``, one batched matmul per layer for both); every parameter lives in one flat buffer, so Adam is a
few in-place operations on it and the target update one ``lerp_``; the gradients are derived by hand
(:mod:`usvnav.learners.sac.gradients`, checked against autograd in the tests), a third of autograd's operations; nothing
synchronises on a Python float per update except the loss the caller asks for. Exploration noise is drawn from
the caller's numpy generator (as the DQN agents draw epsilon), so a run is reproducible from its seed.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from usvnav.learners.common.network import relu_mlp
from usvnav.learners.common.replay import Batch
from usvnav.learners.common.tensors import NetworkView, batch_tensors, check_device
from usvnav.learners.sac.config import SACConfig
from usvnav.learners.sac.gradients import FlatAdam, SACNetworks, Workspace, flatten_parameters, sac_gradients
from usvnav.learners.sac.networks import LOG_STD_MAX, LOG_STD_MIN, Actor, TwinCritic
from usvnav.validate import positive_int

F32 = NDArray[np.float32]


class SACAgent:
    """The actor, the twin critics and their targets, the temperature, their Adam optimisers; batched acting.

    The same interface as the DQN agents where the training loop, checkpoints and policy files meet it (``act``,
    ``greedy``, ``update``, ``tensors`` / ``load_tensors``, ``online`` = the actor, ``updates``); ``continuous``
    tells the loop to step the core with :meth:`usvnav.envs.core.BatchedCore.step_continuous`.
    """

    continuous: ClassVar[bool] = True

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
        self.networks = SACNetworks(self.actor, self.critic, self.critic_target)
        self.log_alpha = nn.Parameter(torch.tensor([math.log(config.init_alpha)], device=self.device))
        self.target_entropy = float(-self.action_dim if config.target_entropy is None else config.target_entropy)
        # One flat buffer for the actor, the critics and the temperature (their losses' parameter sets are
        # disjoint, :mod:`usvnav.learners.sac.gradients`), one for their gradients, one Adam over both; the targets in a
        # second buffer, so Polyak averaging is one lerp_ of the critics' slice.
        params = [*self.actor.parameters(), *self.critic.parameters(), self.log_alpha]
        flat, grad, views = flatten_parameters(params)
        k = len(list(self.actor.parameters()))
        self._grads = (views[:k], views[k:-1], views[-1] if config.autotune_alpha else None)
        self.optim = FlatAdam(flat, grad, config.sac_lr)
        self._workspace = Workspace()  # the update's intermediates, reused (not state: never checkpointed)
        n_actor = sum(p.numel() for p in self.actor.parameters())
        self._critic_flat = flat[n_actor : flat.numel() - 1]  # the temperature is the last element
        self._target_flat = flatten_parameters(list(self.critic_target.parameters()))[0]
        self.online = NetworkView(self.actor, (self.obs_dim, *config.sac_hidden, 2 * self.action_dim), self.device)
        # the stochastic actor's noise comes from a torch generator seeded from the agent's numpy generator
        self._noise = torch.Generator(device=self.device).manual_seed(int(rng.integers(0, 2**62)))
        self.updates = 0
        self._actor_arrays: list[F32] | None = None

    @property
    def alpha(self) -> float:
        """The entropy temperature now."""
        return float(self.log_alpha.detach().exp())

    # --------------------------------------------------------------- acting
    def _mean_log_std(self, obs: F32) -> tuple[F32, F32]:
        """The actor's Gaussian (before the tanh) for each observation, as numpy arrays. On a CPU in numpy on views
        of the actor's weights (the same memory the optimiser updates): a batch of 32 observations takes a few
        numpy calls where torch's dispatch costs several times more (acting is a tenth of a SAC run's loop)."""
        x = np.asarray(obs, np.float32)
        if self.device.type != "cpu":
            with torch.no_grad():
                mean_t, log_std_t = self.actor(torch.as_tensor(x, device=self.device))
            return mean_t.cpu().numpy(), log_std_t.cpu().numpy()
        if self._actor_arrays is None:  # views, built once: the weights are updated in place
            self._actor_arrays = [
                a for w, b in self.actor.linear_params() for a in (w.detach().numpy().T, b.detach().numpy())
            ]
        out = relu_mlp(self._actor_arrays, x)
        d = self.action_dim
        return out[:, :d], np.clip(out[:, d:], LOG_STD_MIN, LOG_STD_MAX)

    def greedy(self, obs: F32, mask: NDArray[np.bool_] | None = None) -> F32:
        """The deterministic action ``tanh(mean)`` for each observation, (N, action_dim) in [-1, 1] (``mask`` is
        the discrete shield's and is ignored)."""
        actions: F32 = np.tanh(self._mean_log_std(obs)[0])
        return actions

    def act(self, obs: F32, epsilon: float, rng: np.random.Generator, mask: NDArray[np.bool_] | None = None) -> F32:
        """Actions drawn from the policy for each observation (the exploration of training), batched; the noise
        is the caller's generator's. The reparameterised sample of ``Actor.sample``, without the log-probability
        that acting does not need. ``epsilon`` and ``mask`` are the discrete learners' (the :class:`Learner`
        interface) and are not used: SAC explores by its own noise."""
        noise = rng.standard_normal((len(obs), self.action_dim)).astype(np.float32)
        mean, log_std = self._mean_log_std(obs)
        actions: F32 = np.tanh(mean + np.exp(log_std) * noise)
        return actions

    # -------------------------------------------------------------- learning
    def update(self, batch: Batch) -> float:
        """One gradient step of the critics, the actor and the temperature on a batch; then the Polyak update
        of the target critics. Returns the critics' loss."""
        cfg = self.config
        tensors = batch_tensors(batch, self.device, cfg.sac_gamma)
        n = tensors[0].shape[0]
        noise = (self._randn(n), self._randn(n))  # the next actions', then the current actions'
        entropy = self.target_entropy if cfg.autotune_alpha else None
        alpha = self.log_alpha.detach().exp()
        critic_loss = sac_gradients(self.networks, alpha, entropy, tensors, noise, self._grads, self._workspace)
        self.optim.step()
        self._target_flat.lerp_(self._critic_flat, cfg.tau)
        self.updates += 1
        return float(critic_loss)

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
        out.update(self.optim.tensors("optim."))
        out["noise_state"] = self._noise.get_state().numpy().copy()
        out["optim.updates"] = np.array([self.updates], np.int64)
        return out

    def load_tensors(self, tensors: dict[str, NDArray[Any]]) -> None:
        self.online.load_state_dict(tensors, "online.")
        for name, net in (("critic", self.critic), ("critic_target", self.critic_target)):
            net.load_state_dict({k: torch.as_tensor(np.asarray(tensors[f"{name}.{k}"])) for k in net.state_dict()})
        with torch.no_grad():
            self.log_alpha.copy_(torch.as_tensor(np.asarray(tensors["log_alpha"])))
        self.optim.load_tensors(tensors, "optim.")
        self._noise.set_state(torch.as_tensor(np.asarray(tensors["noise_state"])))
        self.updates = int(np.asarray(tensors["optim.updates"])[0])
