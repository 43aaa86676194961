"""Checks shared by the typed configs: one place for what a field's annotation already says."""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any, Literal


def literal_choices(tp: Any) -> tuple[Any, ...] | None:
    """The allowed values of a ``Literal[...]`` annotation (``X | None`` included), or None for other types."""
    if typing.get_origin(tp) is Literal:
        return typing.get_args(tp)
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    if len(args) == 1 and typing.get_origin(args[0]) is Literal:
        return typing.get_args(args[0])
    return None


def check_literals(obj: Any) -> None:
    """ValueError naming the first field of dataclass ``obj`` whose value its ``Literal`` annotation forbids."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        choices = literal_choices(hints[f.name])
        value = getattr(obj, f.name)
        if (
            choices is not None
            and value not in choices
            and not (value is None and None in typing.get_args(hints[f.name]))
        ):
            raise ValueError(f"{f.name} must be one of {', '.join(map(repr, choices))}; got {value!r}")


REWARD_LIMIT = 1e6
"""Largest magnitude of a reward coefficient: returns stay far inside float32 (replay and networks), so a reward
never overflows to inf."""


def check_rewards(obj: Any, what: str) -> None:
    """Every field of a reward config is a finite number of magnitude at most :data:`REWARD_LIMIT`."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and abs(v) <= REWARD_LIMIT):
            raise ValueError(f"{what} {f.name} must be a finite number within +-{REWARD_LIMIT:g}, got {v!r}")


def positive_int(name: str, value: Any, minimum: int = 1, maximum: int | None = None) -> None:
    """ValueError unless ``value`` is an int (not a bool) of at least ``minimum`` (and at most ``maximum``)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum or (maximum and value > maximum):
        what = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        what += f" and <= {maximum}" if maximum else ""
        raise ValueError(f"{name} must be {what}, got {value!r}")


MAX_STEP_PX = 20_000
"""The largest map side (``usvnav.maps.io.MAX_SIDE``), and so the longest step and the largest window (px) a
config accepts: anything longer is a typo, and would overflow the arithmetic of positions."""


MAX_EPISODE_STEPS = 100_000
"""Longest episode a config accepts (steps): greedy evaluations run episodes to their end."""


def step_length(name: str, value: Any) -> None:
    """ValueError unless ``value`` is a number of px in (0, :data:`MAX_STEP_PX`]."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not (0 < value <= MAX_STEP_PX):
        raise ValueError(f"{name} must be a positive number of px per step, at most {MAX_STEP_PX}, got {value!r}")


def _int_to_float(value: Any) -> Any:
    """JSON and keyword arguments give 30 for 30.0 at times: take an int where a float is due, nothing else."""
    return float(value) if isinstance(value, int) and not isinstance(value, bool) else value


def from_mapping(cls: Any, data: Any) -> Any:
    """A config dataclass from a mapping (nested configs as mappings or as built instances), each value checked
    against its field's annotation (dacite: lists become tuples, ints floats where floats are due; unknown keys
    refused); then the dataclass validates itself. Any problem is one ValueError naming it."""
    import dacite

    config = dacite.Config(strict=True, cast=[tuple], type_hooks={float: _int_to_float})
    try:
        return dacite.from_dict(cls, data, config=config)
    except (dacite.DaciteError, TypeError, AttributeError) as exc:
        raise ValueError("".join(c if c.isprintable() else repr(c)[1:-1] for c in str(exc))) from None
