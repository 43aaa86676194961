"""The SAC learner's hyperparameters (no torch needed to read or validate them)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from usvnav.validate import positive_int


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
