"""The SAC networks: the tanh-squashed Gaussian actor and the twin critics evaluated as one module."""

from __future__ import annotations

import math

import torch
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
"""Bounds of the actor's log standard deviation (of the Gaussian before the tanh)."""
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def squashed_log_prob(u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log density of ``a = tanh(u)``, ``u ~ N(mean, exp(log_std)^2)`` (independent per dimension), summed over the
    last axis: ``log N(u) - sum log(1 - tanh(u)^2)``, the Jacobian term in the overflow-free form
    ``2 (log 2 - u - softplus(-2 u))``."""
    gauss = -0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2.0 * math.pi)
    jacobian = 2.0 * (math.log(2.0) - u - nn.functional.softplus(-2.0 * u))
    return (gauss - jacobian).sum(dim=-1)


def squashed_sample(
    mean: torch.Tensor, log_std: torch.Tensor, noise: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The reparameterised action ``tanh(u)``, ``u = mean + std * noise``, its log-probability summed over the last
    axis (:func:`squashed_log_prob` with ``(u - mean) / std`` = the noise itself) and ``std``."""
    std = log_std.exp()
    u = torch.addcmul(mean, std, noise)
    jacobian = (math.log(2.0) - u) - nn.functional.softplus(-2.0 * u)  # log(1 - tanh(u)^2) / 2
    logp = (-0.5 * noise.square() - _HALF_LOG_2PI) - log_std - 2.0 * jacobian
    return torch.tanh(u), logp.sum(dim=-1), std


class Actor(nn.Module):
    """``obs -> Linear -> ReLU -> Linear -> ReLU -> (mean, log_std)`` of the Gaussian before the tanh."""

    def __init__(self, obs_dim: int, hidden: tuple[int, int], action_dim: int) -> None:
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(obs_dim, hidden[0]), nn.ReLU(), nn.Linear(hidden[0], hidden[1]), nn.ReLU())
        self.head = nn.Linear(hidden[1], 2 * action_dim)
        self.action_dim = action_dim

    def linear_params(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """(weight ``(out, in)``, bias) of the three layers, input first (the hand-derived gradients' view)."""
        layers = [m for m in (*self.trunk, self.head) if isinstance(m, nn.Linear)]
        return [(m.weight, m.bias) for m in layers]

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.head(self.trunk(obs)).split(self.action_dim, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, obs: torch.Tensor, noise: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised actions ``tanh(mean + std * noise)`` (standard normal noise drawn here if None) and
        their log-probabilities (:func:`squashed_log_prob`, with ``(u - mean) / std`` = the noise itself)."""
        mean, log_std = self(obs)
        if noise is None:
            noise = torch.randn_like(mean)
        action, logp, _ = squashed_sample(mean, log_std, noise)
        return action, logp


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

    def linear_params(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """(weight ``(2, in, out)``, bias ``(2, 1, out)``) of the three layers, input first."""
        return [(m.weight, m.bias) for m in self.layers if isinstance(m, EnsembleLinear)]

    def forward(self, obs: torch.Tensor, action: torch.Tensor, frozen: bool = False) -> torch.Tensor:
        """(2, B) values; ``frozen``: no gradient reaches the critics' weights (the actor's loss)."""
        h = torch.cat([obs, action], dim=-1).expand(2, -1, -1)
        h = torch.relu(self.layers[0](h, frozen))
        h = torch.relu(self.layers[1](h, frozen))
        return self.layers[2](h, frozen).squeeze(-1)
