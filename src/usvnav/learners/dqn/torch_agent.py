"""DQN with PyTorch networks, for observations and networks beyond the paper's tiny MLPs (the generalist).

The same interface as :class:`usvnav.learners.dqn.agent.DQNAgent` (``act``, ``greedy``, ``update``, ``sync_target``,
``tensors`` / ``load_tensors``, ``online.state_dict()``), so the training loop, checkpoints and policy files do
not care which one they drive. What differs: a dueling head (Wang et al. 2016) over two hidden ReLU layers,
Adam or RMSProp, the Huber or squared TD error, gradient-norm clipping, and any torch device. Exploration draws
from the caller's numpy generator, as the numpy agent does; the network is initialised from a torch generator
seeded from the agent's numpy generator, so a run is reproducible from its seed.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from usvnav.learners.common.network import masked_argmax
from usvnav.learners.common.replay import Batch
from usvnav.learners.common.tensors import (
    NetworkView,
    batch_tensors,
    check_device,
    fused_adam,
    load_optimiser_tensors,
    optimiser_tensors,
)
from usvnav.learners.dqn.agent import DQNConfig, epsilon_greedy

F32 = NDArray[np.float32]


class QNet(nn.Module):
    """``obs -> Linear -> ReLU -> Linear -> ReLU ->`` Q (or, dueling, ``V + A - mean(A)``)."""

    def __init__(self, obs_dim: int, hidden: tuple[int, int], n_actions: int, dueling: bool) -> None:
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(obs_dim, hidden[0]), nn.ReLU(), nn.Linear(hidden[0], hidden[1]), nn.ReLU())
        self.dueling = dueling
        self.advantage = nn.Linear(hidden[1], n_actions)
        self.value = nn.Linear(hidden[1], 1) if dueling else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.trunk(x)
        a = self.advantage(h)
        if self.value is None:
            return a
        return self.value(h) + a - a.mean(dim=1, keepdim=True)


class TorchDQNAgent:
    """Online and target Q-networks (PyTorch), their optimiser, and epsilon-greedy batched acting."""

    continuous: ClassVar[bool] = False

    def __init__(
        self, obs_dim: int, n_actions: int, config: DQNConfig, rng: np.random.Generator, device: str = "cpu"
    ) -> None:
        if config.factored:
            raise ValueError("the torch learner has no factored head; use the numpy learner (backend 'numpy')")
        self.config = config
        self.obs_dim, self.n_actions = int(obs_dim), int(n_actions)
        self.device = check_device(device)
        gen = torch.Generator().manual_seed(int(rng.integers(0, 2**62)))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(torch.randint(0, 2**62, (1,), generator=gen)))
            self.net = QNet(self.obs_dim, config.hidden, self.n_actions, config.dueling).to(self.device)
        self.target = QNet(self.obs_dim, config.hidden, self.n_actions, config.dueling).to(self.device)
        self.target.load_state_dict(self.net.state_dict())
        self.target.requires_grad_(False)
        params = self.net.parameters()
        if config.optimizer == "adam":
            self.optim: torch.optim.Optimizer = torch.optim.Adam(params, lr=config.lr, eps=1.5e-4, **fused_adam())
        else:
            self.optim = torch.optim.RMSprop(params, lr=config.lr, alpha=config.rms_alpha, eps=config.rms_eps)
        self.online = NetworkView(self.net, (self.obs_dim, *config.hidden, self.n_actions), self.device)
        self.updates = 0

    # --------------------------------------------------------------- acting
    @torch.no_grad()
    def q_values(self, obs: F32) -> F32:
        q = self.net(torch.as_tensor(np.asarray(obs, np.float32), device=self.device))
        return q.cpu().numpy()

    def greedy(self, obs: F32, mask: NDArray[np.bool_] | None = None) -> NDArray[np.int64]:
        return masked_argmax(self.q_values(obs), mask)

    def act(
        self, obs: F32, epsilon: float, rng: np.random.Generator, mask: NDArray[np.bool_] | None = None
    ) -> NDArray[np.int64]:
        """Epsilon-greedy, batched (as :meth:`usvnav.learners.dqn.agent.DQNAgent.act`)."""
        return epsilon_greedy(self.greedy(obs, mask), self.n_actions, epsilon, rng, mask)

    # -------------------------------------------------------------- learning
    def update(self, batch: Batch) -> float:
        """One gradient step on a batch (Double DQN target if configured); syncs the target every C updates."""
        cfg, dev = self.config, self.device
        obs, action, reward, next_obs, not_done, gamma = batch_tensors(batch, dev, cfg.gamma)
        with torch.no_grad():
            next_t = self.target(next_obs)
            pick = self.net(next_obs) if cfg.double_dqn else next_t
            if batch.next_mask is not None:
                allowed = torch.as_tensor(batch.next_mask, device=dev)
                pick = pick.masked_fill(~allowed, -torch.inf)
            a_star = pick.argmax(dim=1, keepdim=True)
            y = reward + gamma * not_done * next_t.gather(1, a_star).squeeze(1)
        q = self.net(obs).gather(1, action[:, None]).squeeze(1)
        if cfg.loss == "mse":
            loss = torch.mean((q - y) ** 2)
        else:
            loss = nn.functional.smooth_l1_loss(q, y)
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(self.net.parameters(), cfg.max_grad_norm)
        self.optim.step()
        self.updates += 1
        if self.updates % cfg.target_update == 0:
            self.sync_target()
        return float(loss.detach())

    def sync_target(self) -> None:
        self.target.load_state_dict(self.net.state_dict())

    # ---------------------------------------------------------- checkpoints
    def tensors(self) -> dict[str, NDArray[Any]]:
        """Both networks and the optimiser state, as numpy arrays (safetensors-ready; no pickle)."""
        out: dict[str, NDArray[Any]] = {}
        out.update(self.online.state_dict("online."))
        out.update({f"target.{k}": v.detach().cpu().numpy().copy() for k, v in self.target.state_dict().items()})
        out.update(optimiser_tensors(self.optim, "optim."))
        out["optim.updates"] = np.array([self.updates], np.int64)
        return out

    def load_tensors(self, tensors: dict[str, NDArray[Any]]) -> None:
        self.online.load_state_dict(tensors, "online.")
        self.target.load_state_dict(
            {k: torch.as_tensor(np.asarray(tensors[f"target.{k}"])) for k in self.target.state_dict()}
        )
        load_optimiser_tensors(self.optim, tensors, "optim.", self.device)
        self.updates = int(np.asarray(tensors["optim.updates"])[0])
