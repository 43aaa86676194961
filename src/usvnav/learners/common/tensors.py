"""What the PyTorch learners share: the device check, a replay sample as tensors, optimiser state as numpy
arrays, and a torch network seen as the numpy agent's (``state_dict`` of numpy arrays)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from usvnav.learners.common.replay import Batch

F32 = NDArray[np.float32]


def check_device(device: str) -> torch.device:
    """The torch device named ``device``; ValueError if it is not one or is not on this machine."""
    try:
        dev = torch.device(device)
    except RuntimeError as exc:
        raise ValueError(f"device {device!r} is not a torch device ({exc})") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r}: no CUDA device is available on this machine; use --device cpu")
    return dev


def batch_tensors(
    batch: Batch, device: torch.device, gamma: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, float | torch.Tensor]:
    """A replay sample on ``device``: observations, actions, rewards, next observations, ``1 - terminated``, and the
    bootstrap discount (``gamma``, or the n-step memory's per-transition ``gamma^k``)."""
    obs = torch.as_tensor(batch.obs, device=device)
    action = torch.as_tensor(batch.action, device=device)
    reward = torch.as_tensor(batch.reward, device=device)
    next_obs = torch.as_tensor(batch.next_obs, device=device)
    not_done = 1.0 - torch.as_tensor(batch.terminated, device=device)
    discount = gamma if batch.discount is None else torch.as_tensor(batch.discount, device=device)
    return obs, action, reward, next_obs, not_done, discount


def fused_adam() -> dict[str, bool]:
    """``torch.optim.Adam``'s ``fused=True`` where this torch has the fused CPU and CUDA kernel (2.4 on): one
    kernel over every parameter instead of a dozen ops per tensor, 0.4-1 ms of the generalist's 9 ms update
    (``docs/measurements/performance.md``); the same state (``step``, ``exp_avg``, ``exp_avg_sq``), so
    checkpoints of either kind resume in both."""
    return {"fused": True} if torch.__version__ >= "2.4" else {}


def optimiser_tensors(optim: torch.optim.Optimizer, prefix: str) -> dict[str, NDArray[Any]]:
    """An optimiser's per-parameter state as numpy arrays named ``PREFIX<param index>.<name>``."""
    out: dict[str, NDArray[Any]] = {}
    for i, s in optim.state_dict()["state"].items():
        for name, value in s.items():
            out[f"{prefix}{i}.{name}"] = torch.as_tensor(value).detach().cpu().numpy().copy().reshape(np.shape(value))
    return out


def load_optimiser_tensors(
    optim: torch.optim.Optimizer, tensors: dict[str, NDArray[Any]], prefix: str, device: torch.device
) -> None:
    """Restore :func:`optimiser_tensors` into an optimiser over the same parameters."""
    sd = optim.state_dict()
    params = [i for group in sd["param_groups"] for i in group["params"]]
    state: dict[int, dict[str, torch.Tensor]] = {}
    for i in params:
        head = f"{prefix}{i}."
        keys = [k for k in tensors if k.startswith(head)]
        if keys:
            state[i] = {k[len(head) :]: torch.as_tensor(np.asarray(tensors[k])).to(device) for k in keys}
            if "step" in state[i]:
                state[i]["step"] = state[i]["step"].to("cpu", torch.float32).reshape(())
    optim.load_state_dict({"state": state, "param_groups": sd["param_groups"]})


class NetworkView:
    """The online network seen as the numpy agent's: ``state_dict()`` of numpy arrays, ``load_state_dict``,
    ``sizes``."""

    def __init__(self, net: nn.Module, sizes: tuple[int, ...], device: torch.device) -> None:
        self.net, self.sizes, self.device = net, sizes, device

    def state_dict(self, prefix: str = "") -> dict[str, F32]:
        return {f"{prefix}{k}": v.detach().cpu().numpy().copy() for k, v in self.net.state_dict().items()}

    def load_state_dict(self, tensors: dict[str, NDArray[Any]], prefix: str = "") -> None:
        own = self.net.state_dict()
        for k, v in own.items():
            key = f"{prefix}{k}"
            if key not in tensors:
                raise ValueError(f"checkpoint has no tensor {key!r}")
            if tuple(np.shape(tensors[key])) != tuple(v.shape):
                raise ValueError(
                    f"tensor {key!r} has shape {np.shape(tensors[key])}, the network needs {tuple(v.shape)}"
                )
        self.net.load_state_dict({k: torch.as_tensor(np.asarray(tensors[f"{prefix}{k}"])) for k in own})
