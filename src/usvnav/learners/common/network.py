"""The Q-network: an MLP with two hidden ReLU layers (paper III-D, Fig. 9), as numpy arrays with a hand-derived
backward pass, and its PyTorch twin.

Why numpy for training: the paper's networks are tiny (3 -> 12 -> 13 -> 13 has 389 parameters), and at that size
a PyTorch eager update (autograd + ``torch.optim.RMSprop``) is almost all framework overhead, several times the
cost of the same maths in a dozen numpy calls on one flat parameter buffer (``benchmarks/vs_sb3.py`` measures
the whole learner against Stable-Baselines3). The PyTorch twin (:func:`torch_q_network`, :func:`to_torch`) is
the reference: ``tests/test_dqn.py`` checks that gradients and RMSProp steps here match ``torch.autograd`` and
``torch.optim.RMSprop`` to float32 precision, and trained weights load into it directly (same tensor names and
layouts as ``nn.Sequential``'s ``state_dict``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

F32 = NDArray[np.float32]

# Names follow torch.nn.Sequential(Linear, ReLU, Linear, ReLU, Linear).state_dict().
LAYER_NAMES = ("0", "2", "4")


def joint_values(out: F32, branches: int, n_actions: int) -> F32:
    """Per-vessel values (B, k * branches) -> joint-action values ``sum_i Q_i(s, a_i)`` (B, n_actions) of a
    factored head: joint action ``a`` is vessel 0's choice slowest, the last vessel's fastest."""
    b = branches
    k = out.shape[1] // b
    q = np.zeros((out.shape[0],) + (b,) * k, np.float32)
    for i in range(k):
        shape = [out.shape[0]] + [1] * k
        shape[1 + i] = b
        q += out[:, i * b : (i + 1) * b].reshape(shape)
    return q.reshape(out.shape[0], n_actions)


def masked_argmax(q: F32, mask: NDArray[np.bool_] | None) -> NDArray[np.int64]:
    """The best action of each row of ``q`` among the allowed ones of ``mask`` (all when None)."""
    if mask is not None:
        q = np.where(mask, q, -np.inf)
    best: NDArray[np.int64] = q.argmax(axis=1)
    return best


def relu_mlp(params: Sequence[F32], x: F32) -> F32:
    """``x @ W1 + b1 -> ReLU -> @ W2 + b2 -> ReLU -> @ W3 + b3`` for ``params = (W1, b1, W2, b2, W3, b3)``, each
    ``W`` of shape ``(in, out)``: the forward pass of :class:`MLP` and of SAC's acting."""
    w1, b1, w2, b2, w3, b3 = params
    h = np.maximum(x @ w1 + b1, 0.0)
    h = np.maximum(h @ w2 + b2, 0.0)
    out: F32 = h @ w3 + b3
    return out


class MLP:
    """``obs -> Linear -> ReLU -> Linear -> ReLU -> Linear -> Q``; parameters live in one flat float32 buffer.

    ``weights[i]`` has shape ``(in, out)`` (so the forward pass is ``x @ W + b``); :meth:`state_dict` exports the
    torch layout ``(out, in)``.
    """

    def __init__(self, sizes: Sequence[int], rng: np.random.Generator | None = None) -> None:
        sizes = tuple(int(s) for s in sizes)
        if len(sizes) != 4 or min(sizes) < 1:
            raise ValueError(f"MLP needs (obs_dim, hidden1, hidden2, n_actions), all >= 1; got {sizes}")
        self.sizes = sizes
        shapes = []
        for n_in, n_out in zip(sizes[:-1], sizes[1:]):
            shapes += [(n_in, n_out), (n_out,)]
        self.shapes = shapes
        total = sum(math.prod(s) for s in shapes)
        self.flat = np.zeros(total, np.float32)
        self.params = self._views(self.flat)
        if rng is not None:
            self.init(rng)

    def _views(self, buf: F32) -> list[F32]:
        out, i = [], 0
        for s in self.shapes:
            n = math.prod(s)
            out.append(buf[i : i + n].reshape(s))
            i += n
        return out

    def views_of(self, buf: F32) -> list[F32]:
        """Views with this network's parameter shapes into another flat buffer (gradients, optimiser state)."""
        return self._views(buf)

    def init(self, rng: np.random.Generator) -> None:
        """PyTorch's default ``nn.Linear`` initialisation: U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for W and b."""
        for k in range(0, len(self.params), 2):
            fan_in = self.params[k].shape[0]
            bound = 1.0 / math.sqrt(fan_in)
            self.params[k][...] = rng.uniform(-bound, bound, self.params[k].shape)
            self.params[k + 1][...] = rng.uniform(-bound, bound, self.params[k + 1].shape)

    def copy_from(self, other: MLP) -> None:
        if other.sizes != self.sizes:
            raise ValueError(f"network shapes differ: {other.sizes} vs {self.sizes}")
        self.flat[...] = other.flat

    def forward(self, x: F32) -> F32:
        return relu_mlp(self.params, x)

    def forward_cached(self, x: F32) -> tuple[F32, tuple[F32, F32, F32]]:
        """Forward pass that keeps the activations the backward pass needs."""
        w1, b1, w2, b2, w3, b3 = self.params
        h1 = np.maximum(x @ w1 + b1, 0.0)
        h2 = np.maximum(h1 @ w2 + b2, 0.0)
        q: F32 = h2 @ w3 + b3
        return q, (x, h1, h2)

    def backward(self, cache: tuple[F32, F32, F32], dq: F32, grads: list[F32]) -> None:
        """Write dL/dparams into ``grads`` (views from :meth:`views_of`) given dL/dq."""
        x, h1, h2 = cache
        _, _, w2, _, w3, _ = self.params
        g1, gb1, g2, gb2, g3, gb3 = grads
        np.matmul(h2.T, dq, out=g3)
        dq.sum(axis=0, out=gb3)
        dh2 = dq @ w3.T
        dh2 *= h2 > 0  # ReLU'(z) = 1 where the output is positive, as in torch
        np.matmul(h1.T, dh2, out=g2)
        dh2.sum(axis=0, out=gb2)
        dh1 = dh2 @ w2.T
        dh1 *= h1 > 0
        np.matmul(x.T, dh1, out=g1)
        dh1.sum(axis=0, out=gb1)

    def state_dict(self, prefix: str = "") -> dict[str, F32]:
        """Tensors named and laid out as ``nn.Sequential``'s ``state_dict`` (weights ``(out, in)``), copied."""
        out = {}
        for name, k in zip(LAYER_NAMES, range(0, len(self.params), 2)):
            # Copies, never views: a snapshot (the best policy so far) must not follow later updates.
            out[f"{prefix}{name}.weight"] = self.params[k].T.copy()
            out[f"{prefix}{name}.bias"] = self.params[k + 1].copy()
        return out

    def load_state_dict(self, tensors: dict[str, NDArray[np.float32]], prefix: str = "") -> None:
        """Inverse of :meth:`state_dict`; raises ValueError on a missing tensor or a shape mismatch."""
        for name, k in zip(LAYER_NAMES, range(0, len(self.params), 2)):
            for suffix, idx, transpose in (("weight", k, True), ("bias", k + 1, False)):
                key = f"{prefix}{name}.{suffix}"
                if key not in tensors:
                    raise ValueError(f"checkpoint has no tensor {key!r}")
                t = np.asarray(tensors[key])
                t = t.T if transpose else t
                if t.shape != self.params[idx].shape:
                    raise ValueError(
                        f"checkpoint tensor {key!r} has shape {np.asarray(tensors[key]).shape}, the network "
                        f"{self.sizes} needs {self.params[idx].T.shape if transpose else self.params[idx].shape}"
                    )
                self.params[idx][...] = t


def torch_q_network(sizes: Sequence[int]):  # type: ignore[no-untyped-def]
    """The same architecture as a ``torch.nn.Sequential`` (load :meth:`MLP.state_dict` into it)."""
    import torch.nn as nn

    d, h1, h2, n = (int(s) for s in sizes)
    return nn.Sequential(nn.Linear(d, h1), nn.ReLU(), nn.Linear(h1, h2), nn.ReLU(), nn.Linear(h2, n))


def to_torch(mlp: MLP):  # type: ignore[no-untyped-def]
    """A ``torch.nn.Sequential`` carrying this network's weights, for inference or further training in PyTorch."""
    import torch

    net = torch_q_network(mlp.sizes)
    net.load_state_dict({k: torch.from_numpy(v.copy()) for k, v in mlp.state_dict().items()})
    return net
