"""The gradients of SAC's three losses, derived by hand, and Adam on one flat parameter buffer.

Why by hand: at the sizes of these tasks (a 64 x 64 actor, twin 64 x 64 critics, batches of 256) an eager
PyTorch update with autograd and ``torch.optim.Adam`` is mostly framework overhead: about 300 tensor operations,
each a few microseconds of dispatch, around one millisecond of arithmetic. Written out, the same maths is about
a third of the operations (the ReLU networks' backward passes are a few matmuls each), Adam is six in-place
operations on one flat buffer and the Polyak update one ``lerp_``. It runs on any torch device as the autograd
version does. :func:`reference_losses` is that autograd version; ``tests/test_sac.py`` checks the gradients
here against it to float32 precision, term by term.

The losses, on a batch of ``B`` transitions ``(o, a, r, o', d)`` with the actor's reparameterised samples
``a~ = tanh(u)``, ``u = mean(o) + std(o) * eps`` (and ``a'~`` at ``o'``), ``alpha = exp(log_alpha)``:

* critics: ``0.5 * sum_k mean_B (Q_k(o, a) - y)^2``, ``y = r + gamma (1 - d) (min_k Qtarget_k(o', a'~) - alpha
  log pi(a'~|o'))`` a constant;
* actor: ``mean_B (alpha log pi(a~|o) - min_k Q_k(o, a~))`` with the critics' weights constant;
* temperature: ``-mean_B log_alpha (log pi(a~|o) + target_entropy)`` with ``log pi`` constant.

Their parameter sets are disjoint, so one gradient buffer holds all three.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from usvnav.learners.sac.networks import LOG_STD_MAX, LOG_STD_MIN, Actor, TwinCritic, squashed_sample


def _relu_backward_(grad: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """``grad`` zeroed in place where the ReLU's output ``out`` is not positive (one kernel, autograd's own)."""
    result: torch.Tensor = torch.ops.aten.threshold_backward.grad_input(grad, out, 0.0, grad_input=grad)
    return result


def flatten_parameters(params: list[nn.Parameter]) -> tuple[torch.Tensor, torch.Tensor, list[torch.Tensor]]:
    """Move ``params`` into one flat buffer (each parameter becomes a view of it, values kept) and return the
    buffer, a gradient buffer of its size and that buffer's views of the parameters' shapes, in their order."""
    flat = torch.cat([p.detach().reshape(-1) for p in params])
    grad = torch.zeros_like(flat)
    views, i = [], 0
    for p in params:
        n = p.numel()
        p.data = flat[i : i + n].view_as(p)
        views.append(grad[i : i + n].view_as(p))
        i += n
    return flat, grad, views


class FlatAdam:
    """``torch.optim.Adam`` (no weight decay, no AMSGrad) on one flat parameter buffer and its gradient."""

    def __init__(
        self, flat: torch.Tensor, grad: torch.Tensor, lr: float, betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ) -> None:  # fmt: skip
        self.flat, self.grad = flat, grad
        self.lr, self.betas, self.eps = float(lr), (float(betas[0]), float(betas[1])), float(eps)
        self.exp_avg = torch.zeros_like(flat)
        self.exp_avg_sq = torch.zeros_like(flat)
        self._denom = torch.empty_like(flat)  # reused: a fresh buffer of this size costs a page fault per page
        self.steps = 0

    def tensors(self, prefix: str) -> dict[str, NDArray[Any]]:
        """The moments and the step count as numpy arrays named ``PREFIX<name>`` (checkpoints)."""
        return {
            f"{prefix}exp_avg": self.exp_avg.cpu().numpy().copy(),
            f"{prefix}exp_avg_sq": self.exp_avg_sq.cpu().numpy().copy(),
            f"{prefix}steps": np.array([self.steps], np.int64),
        }

    def load_tensors(self, tensors: dict[str, NDArray[Any]], prefix: str) -> None:
        for name in ("exp_avg", "exp_avg_sq"):
            value = np.asarray(tensors[f"{prefix}{name}"])
            if value.shape != tuple(self.flat.shape):
                raise ValueError(
                    f"tensor {prefix}{name!r} has shape {value.shape}, the optimiser needs {tuple(self.flat.shape)}"
                )
            getattr(self, name).copy_(torch.as_tensor(value))
        self.steps = int(np.asarray(tensors[f"{prefix}steps"])[0])

    def step(self) -> None:
        b1, b2 = self.betas
        self.steps += 1
        self.exp_avg.lerp_(self.grad, 1.0 - b1)
        self.exp_avg_sq.mul_(b2).addcmul_(self.grad, self.grad, value=1.0 - b2)
        correction1, correction2 = 1.0 - b1**self.steps, 1.0 - b2**self.steps
        denom = torch.sqrt(self.exp_avg_sq, out=self._denom).div_(math.sqrt(correction2)).add_(self.eps)
        self.flat.addcdiv_(self.exp_avg, denom, value=-self.lr / correction1)


class Workspace:
    """The passes' intermediate tensors, allocated once and reused by every update of the same batch size.

    Why: a fresh tensor of 128 KiB or more is a fresh mapping from the C allocator, and touching its pages again
    costs a page fault each; the critics' activations of a 256-batch are 256 KiB each, and allocating them anew
    every update took a large share of the update (docs/measurements/sac.md). Each name is one buffer; a pass never
    reuses a name it still needs."""

    def __init__(self) -> None:
        self._buffers: dict[str, torch.Tensor] = {}

    def __call__(self, name: str, shape: tuple[int, ...], like: torch.Tensor) -> torch.Tensor:
        """The buffer ``name`` of ``shape`` with ``like``'s dtype and device (contents undefined)."""
        buf = self._buffers.get(name)
        if buf is None or buf.shape != shape or buf.dtype != like.dtype or buf.device != like.device:
            buf = self._buffers[name] = torch.empty(shape, dtype=like.dtype, device=like.device)
        return buf


class _ActorPass:
    """The actor's forward pass on ``obs`` with the reparameterisation noise ``eps``, keeping what its backward
    pass needs."""

    def __init__(self, actor: Actor, obs: torch.Tensor, eps: torch.Tensor, ws: Workspace) -> None:
        (w1, b1), (w2, b2), (wh, bh) = actor.linear_params()
        self.obs, self.ws = obs, ws
        rows = obs.shape[0]
        self.h1 = torch.addmm(b1, obs, w1.t(), out=ws("actor.h1", (rows, w1.shape[0]), obs)).relu_()
        self.h2 = torch.addmm(b2, self.h1, w2.t(), out=ws("actor.h2", (rows, w2.shape[0]), obs)).relu_()
        mean, raw = torch.addmm(bh, self.h2, wh.t()).split(actor.action_dim, dim=-1)
        log_std = raw.clamp(LOG_STD_MIN, LOG_STD_MAX)
        self.in_range = (raw >= LOG_STD_MIN) & (raw <= LOG_STD_MAX)
        self.eps = eps
        self.action, self.logp, self.std = squashed_sample(mean, log_std, eps)

    def backward(
        self, actor: Actor, rows: slice, d_action: torch.Tensor, d_logp: torch.Tensor, grads: list[torch.Tensor]
    ) -> None:
        """Gradients of ``sum(d_action * action) + sum(d_logp * logp)`` over the batch's ``rows`` (the others'
        weight 0) into the actor's six gradient views."""
        a, std, eps = self.action[rows], self.std[rows], self.eps[rows]
        h1, h2 = self.h1[rows], self.h2[rows]
        # d action / d u = 1 - a^2; d logp / d u = 2 a (the Jacobian term); d logp / d log_std = -1 (+ via u)
        d_u = torch.addcmul(d_action * (1.0 - a.square()), a, d_logp[:, None], value=2.0)
        d_log_std = torch.addcmul(-d_logp[:, None], d_u, std * eps) * self.in_range[rows]
        d_out = torch.cat([d_u, d_log_std], dim=-1)
        _, (w2, _), (wh, _) = actor.linear_params()
        g1w, g1b, g2w, g2b, ghw, ghb = grads
        torch.mm(d_out.t(), h2, out=ghw)
        torch.sum(d_out, dim=0, out=ghb)
        d_z2 = _relu_backward_(torch.mm(d_out, wh, out=self.ws("actor.d_z2", h2.shape, h2)), h2)
        torch.mm(d_z2.t(), h1, out=g2w)
        torch.sum(d_z2, dim=0, out=g2b)
        d_z1 = _relu_backward_(torch.mm(d_z2, w2, out=self.ws("actor.d_z1", h1.shape, h1)), h1)
        torch.mm(d_z1.t(), self.obs[rows], out=g1w)
        torch.sum(d_z1, dim=0, out=g1b)


class _CriticPass:
    """The twin critics' forward pass on ``(obs, action)``, (2, B) values, keeping what the backward needs; its
    buffers are the workspace's ``TAG.*``."""

    def __init__(self, critic: TwinCritic, obs: torch.Tensor, action: torch.Tensor, ws: Workspace, tag: str) -> None:
        (w1, b1), (w2, b2), (w3, b3) = critic.linear_params()
        self.ws, self.tag = ws, tag
        rows = obs.shape[0]
        x = torch.cat([obs, action], dim=-1, out=ws(f"{tag}.x", (rows, w1.shape[1]), obs))
        self.x = x.expand(2, -1, -1)
        self.h1 = torch.baddbmm(b1, self.x, w1, out=ws(f"{tag}.h1", (2, rows, w1.shape[2]), obs)).relu_()
        self.h2 = torch.baddbmm(b2, self.h1, w2, out=ws(f"{tag}.h2", (2, rows, w2.shape[2]), obs)).relu_()
        # the one-output layer as a product and a sum: a batched matmul with one column is several times slower
        product = torch.mul(self.h2, w3.transpose(1, 2), out=ws(f"{tag}.product", self.h2.shape, obs))
        self.q = torch.sum(product, dim=-1).add_(b3.squeeze(-1))

    def backward(
        self, critic: TwinCritic, d_q: torch.Tensor, n: int, obs_dim: int, grads: list[torch.Tensor]
    ) -> torch.Tensor:
        """For ``d_q`` (2, B): the gradients of ``sum(d_q[:, :n] * q[:, :n])`` into the critics' six gradient
        views, and d ``sum(d_q[:, n:] * q[:, n:])`` / d action, (B - n, action_dim), with the weights constant
        (the critics' loss on the first ``n`` rows, the actor's on the rest: one backward chain for both)."""
        (w1, _), (w2, _), (w3, _) = critic.linear_params()
        g1w, g1b, g2w, g2b, g3w, g3b = grads
        ws, tag, h1, h2 = self.ws, self.tag, self.h1, self.h2
        d_q = d_q.unsqueeze(-1)  # (2, B, 1)
        first = slice(None, n)
        product = torch.mul(h2[:, first], d_q[:, first], out=ws(f"{tag}.d_w3", h2[:, first].shape, h2))
        torch.sum(product, dim=1, out=g3w.squeeze(-1))
        torch.sum(d_q[:, first], dim=1, keepdim=True, out=g3b)
        d_z2 = _relu_backward_(torch.mul(d_q, w3.transpose(1, 2), out=ws(f"{tag}.d_z2", h2.shape, h2)), h2)
        torch.bmm(h1[:, first].transpose(1, 2), d_z2[:, first], out=g2w)
        torch.sum(d_z2[:, first], dim=1, keepdim=True, out=g2b)
        d_z1 = _relu_backward_(torch.bmm(d_z2, w2.transpose(1, 2), out=ws(f"{tag}.d_z1", h1.shape, h1)), h1)
        torch.bmm(self.x[:, first].transpose(1, 2), d_z1[:, first], out=g1w)
        torch.sum(d_z1[:, first], dim=1, keepdim=True, out=g1b)
        return torch.bmm(d_z1[:, n:], w1[:, obs_dim:].transpose(1, 2)).sum(dim=0)


def alpha_gradient(logp: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """d/d log_alpha of the temperature's loss ``-mean(log_alpha (log pi + target_entropy))``: negative (the
    temperature rises under gradient descent) while the policy's entropy ``-mean(log pi)`` is below the target,
    positive above."""
    return -(logp.mean() + target_entropy)


class SACNetworks(NamedTuple):
    actor: Actor
    critic: TwinCritic
    critic_target: TwinCritic


BatchTensors = tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, float | torch.Tensor]
""":func:`usvnav.learners.common.tensors.batch_tensors`' tuple: obs, action, reward, next obs, 1 - terminated,
discount."""


def sac_gradients(
    nets: SACNetworks,
    alpha: torch.Tensor,
    target_entropy: float | None,
    batch: BatchTensors,
    noise: tuple[torch.Tensor, torch.Tensor],
    grads: tuple[list[torch.Tensor], list[torch.Tensor], torch.Tensor | None],
    workspace: Workspace | None = None,
) -> torch.Tensor:
    """Write the gradients of the three losses (module docstring) into ``grads`` = (the actor's six views, the
    critics' six, the log-temperature's or None when it is not tuned); return the critics' loss. ``batch`` is
    :func:`usvnav.learners.common.tensors.batch_tensors`' tuple (``gamma`` already the discount), ``noise`` the standard
    normal draws of the next and of the current actions, ``target_entropy`` None when the temperature is fixed,
    ``workspace`` the buffers of earlier updates to reuse (None: fresh ones)."""
    actor, critic, critic_target = nets
    ws = Workspace() if workspace is None else workspace
    obs, action, reward, next_obs, not_done, gamma = batch
    n = obs.shape[0]
    with torch.no_grad():
        # One actor pass for the next actions (rows :n) and the current ones (n:), one pass of the online critics
        # for the replayed actions (:n, the critics' loss) and the current ones (n:, the actor's loss).
        actor_pass = _ActorPass(actor, torch.cat([next_obs, obs]), torch.cat(noise), ws)
        next_action, next_logp = actor_pass.action[:n], actor_pass.logp[:n]
        pi_action, pi_logp = actor_pass.action[n:], actor_pass.logp[n:]
        next_q = _CriticPass(critic_target, next_obs, next_action, ws, "target").q.min(dim=0).values
        y = reward + gamma * not_done * (next_q - alpha * next_logp)
        critic_pass = _CriticPass(critic, torch.cat([obs, obs]), torch.cat([action, pi_action]), ws, "online")
        err = critic_pass.q[:, :n] - y
        pi_q = critic_pass.q[:, n:]
        second = pi_q[1] < pi_q[0]  # the smaller critic per sample (ties: the first, as min)
        d_pi_q = torch.stack([~second, second]).to(pi_q.dtype).mul_(-1.0 / n)
        d_action = critic_pass.backward(critic, torch.cat([err / n, d_pi_q], dim=1), n, obs.shape[1], grads[1])
        actor_pass.backward(actor, slice(n, None), d_action, (alpha / n).expand_as(pi_logp), grads[0])
        if grads[2] is not None and target_entropy is not None:
            grads[2].copy_(alpha_gradient(pi_logp, target_entropy))
        return 0.5 * err.square().mean(dim=1).sum()


def reference_losses(
    nets: SACNetworks,
    log_alpha: torch.Tensor,
    target_entropy: float | None,
    batch: BatchTensors,
    noise: tuple[torch.Tensor, torch.Tensor],
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The three losses with autograd (critics', actor's, temperature's; the reference :func:`sac_gradients` is
    checked against): the textbook formulation with ``Actor.sample`` and ``TwinCritic.forward``."""
    actor, critic, critic_target = nets
    obs, action, reward, next_obs, not_done, gamma = batch
    alpha = log_alpha.detach().exp()
    with torch.no_grad():
        next_action, next_logp = actor.sample(next_obs, noise[0])
        next_q = critic_target(next_obs, next_action).min(dim=0).values - alpha * next_logp
        y = reward + gamma * not_done * next_q
    critic_loss = 0.5 * ((critic(obs, action) - y) ** 2).mean(dim=1).sum()
    pi, logp = actor.sample(obs, noise[1])
    actor_loss = (alpha * logp - critic(obs, pi, frozen=True).min(dim=0).values).mean()
    entropy = 0.0 if target_entropy is None else target_entropy
    alpha_loss = -(log_alpha * (logp.detach() + entropy)).mean()
    return critic_loss, actor_loss, alpha_loss
