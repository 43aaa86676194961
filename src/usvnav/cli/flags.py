"""Command-line flags built from the config dataclasses: one flag per setting, its help the field's docstring.

As CleanRL does with ``tyro``, the typed configs are the single source of the ``usvnav train`` options, so a new
field is one line in one place. The flag of a setting is its name with dashes (``--updates-per-step``), or the
field's ``metadata["flag"]``; a bool becomes ``--x/--no-x``; an int field with ``metadata["const"]`` becomes a
switch worth that value (``--factored`` = 3 per-vessel branches); a ``Literal`` lists its choices; a pair of ints
takes two values. Fields of other shapes (the formation's ranges and offsets) have no flag. Every flag defaults
to "not given", so a preset's or scenario's value stands unless the user gives one.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import math
import re
import textwrap
import typing
from typing import Any

from usvnav.training.config import TrainConfig, resolve_config, train_leaves
from usvnav.validate import literal_choices

NOT_FLAGS = frozenset({"map", "preset"})
"""Settings the ``train`` command sets through its own options (``--scenario`` / ``--map``, ``--preset``)."""


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstrings under a dataclass's fields (the string literal that follows each annotated name)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def _number(kind: type) -> Any:
    def parse(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be {'an integer' if kind is int else 'a number'}, got {text!r}"
            ) from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        return v

    parse.__name__ = kind.__name__
    return parse


def _short_help(doc: str) -> str:
    """The first sentence of a field docstring, reStructuredText roles and literals as plain text."""
    first = re.split(r"(?<=[a-z)\]0-9])\. (?=[A-Z])", doc)[0].rstrip(".")
    first = re.sub(r":\w+:`~?([^`]+)`", r"\1", first).replace("``", "")
    return first.replace("%", "%%")


def add_setting_flags(parser: argparse.ArgumentParser, kind: str) -> dict[str, str]:
    """Add one flag per setting of a task's :class:`TrainConfig`; returns ``{argparse dest: setting name}``."""
    from usvnav.envs import ENV_CONFIGS

    defaults = resolve_config(kind)
    dests: dict[str, str] = {}
    for path, f, owner in train_leaves(kind):
        if f.name in NOT_FLAGS or (f.metadata.get("map_task") and not ENV_CONFIGS[kind].uses_map):
            continue
        tp = typing.get_type_hints(owner)[f.name]
        kwargs = _argparse_kwargs(tp, f)
        if kwargs is None:
            continue
        default = _value_at(defaults, path)
        doc = _short_help(field_docs(owner).get(f.name, ""))
        shown = default if "const" not in f.metadata else bool(default)
        shown_text = "the map's own" if f.metadata.get("map_task") else _show(shown)
        kwargs["help"] = f"{doc} (default: {shown_text})"
        flag = "--" + f.metadata.get("flag", f.name).replace("_", "-")
        action = parser.add_argument(flag, dest=f.name, default=None, **kwargs)
        dests[action.dest] = f.name
    return dests


def _argparse_kwargs(tp: Any, f: dataclasses.Field[Any]) -> dict[str, Any] | None:
    """argparse options for a field of annotation ``tp`` (None: the field has no flag)."""
    optional = [a for a in typing.get_args(tp) if a is not type(None)]
    base = optional[0] if type(None) in typing.get_args(tp) and len(optional) == 1 else tp  # X | None -> X
    choices = literal_choices(tp)
    if "const" in f.metadata:
        return {"action": argparse.BooleanOptionalAction}
    if choices is not None:
        return {"choices": list(choices)}
    if base is bool:
        return {"action": argparse.BooleanOptionalAction}
    if base in (int, float):
        return {"type": _number(base), "metavar": f.metadata.get("metavar", f.name.upper() if base is int else "X")}
    if base is str:
        return {"type": str, "metavar": f.metadata.get("metavar", f.name.upper())}
    args = typing.get_args(base)
    if typing.get_origin(base) is tuple and len(set(args)) == 1 and args[0] in (int, float) and len(args) in (2, 3):
        kind = args[0]
        metavar = f.metadata.get("metavar", ("H1", "H2") if kind is int else ("LO", "HI"))
        return {"type": _number(kind), "nargs": len(args), "metavar": metavar}
    return None


def _value_at(cfg: TrainConfig, path: str) -> Any:
    obj: Any = cfg
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _show(v: Any) -> str:
    if isinstance(v, tuple):
        return " ".join(map(str, v))
    return f"{v:g}" if isinstance(v, float) else str(v)


def given_settings(args: argparse.Namespace, dests: dict[str, str]) -> dict[str, Any]:
    """The settings the user gave on the command line (switches with a ``const`` mapped to it or 0)."""
    out: dict[str, Any] = {}
    consts = {f.name: f.metadata["const"] for _, f, _ in train_leaves(args.kind) if "const" in f.metadata}
    for dest, name in dests.items():
        value = vars(args).get(dest)
        if value is None:
            continue
        if name in consts:
            value = consts[name] if value else 0
        out[name] = tuple(value) if isinstance(value, list) else value
    return out
