"""JSON Schemas (draft 2020-12) of every JSON file usvnav writes, shipped with the package as
``usvnav/schemas/NAME.schema.json``:

* ``plan``: ``usvnav plan METHOD --json FILE`` (and :meth:`usvnav.Route.to_json`, ``usvnav demo``);
* ``eval``: ``usvnav eval RUN`` (``RUN/eval.json``): a single USV's or a formation's rollout, a generalist's
  held-out missions;
* ``config``, ``summary``, ``policy``, ``population``: ``RUN/config.json``, ``summary.json``, ``policy.json``,
  ``population.json`` of ``usvnav train``;
* ``map-sidecar``: a map's sidecar ``NAME.json`` (``usvnav maps build``, ``maps show --png/--npy``, the harbour
  presets);
* ``bench``: ``usvnav bench ... --out DIR`` (``DIR/results.json``); ``sweep``: ``SWEEP/sweep.json``;
* ``geojson``: the route GeoJSON of ``plan --export-geojson`` and ``usvnav export --geojson``;
* ``provenance``: the provenance JSON of a policy shipped in the package.

usvnav writes strict JSON (:mod:`usvnav.io`): no NaN or Infinity, ``null`` where a value does not exist. The
schemas say which values may be ``null``; :func:`validate` also treats a non-finite float (what a lenient parser
makes of ``NaN``) as no JSON number, so it never passes as one.

>>> import json
>>> from usvnav import schemas
>>> schemas.validate("plan", json.loads(open("p.json").read()))  # SchemaError if it does not match

This module imports only the standard library; :func:`validate` imports ``jsonschema`` when first called.
``usvnav export`` validates a plan file with it before reading it.
"""

from __future__ import annotations

import json
import math
from functools import cache
from importlib import resources
from typing import Any

FORMATS = (
    "plan",
    "eval",
    "config",
    "summary",
    "policy",
    "population",
    "map-sidecar",
    "bench",
    "sweep",
    "geojson",
    "provenance",
)
"""The name of every schema (``usvnav/schemas/NAME.schema.json``)."""


class SchemaError(ValueError):
    """A document that does not match its schema: one line naming the first failing place (``$.a.b[2]``)."""


@cache
def _text(name: str) -> str:
    if name not in FORMATS:
        raise ValueError(f"unknown schema {name!r}; known: {', '.join(FORMATS)}")
    return resources.files(__name__).joinpath(f"{name}.schema.json").read_text(encoding="utf-8")


def schema(name: str) -> dict[str, Any]:
    """The JSON Schema of the format ``name`` (one of :data:`FORMATS`), a fresh dict."""
    loaded: dict[str, Any] = json.loads(_text(name))
    return loaded


def validate(name: str, obj: Any) -> None:
    """Check ``obj`` (a parsed document) against the schema ``name``; :class:`SchemaError` naming the first
    failing place otherwise (the most relevant error, as ``jsonschema.exceptions.best_match`` ranks them)."""
    validator = _validator(name)
    from jsonschema.exceptions import best_match

    error = best_match(validator.iter_errors(obj))
    if error is not None:
        where = "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in error.absolute_path)
        message = error.message
        shown = repr(error.instance)
        if len(shown) > 80:  # the messages start with the value itself: a whole path of poses, say
            message = message.replace(shown, _short(error.instance))
        message = " ".join(message.split())
        raise SchemaError(f"{name}: {where}: {message[:300]}")


def _short(value: Any) -> str:
    """A long value as a few words: its type and size."""
    if isinstance(value, list):
        return f"an array of {len(value)} items"
    if isinstance(value, dict):
        keys = ", ".join(map(str, list(value)[:6]))
        return f"an object ({keys}{', ...' if len(value) > 6 else ''})"
    return repr(value)[:60] + "..."


def _finite_number(checker: Any, instance: Any) -> bool:
    """JSON's number: an int or a finite float, never a bool (NaN and Infinity are no JSON values)."""
    if isinstance(instance, bool) or not isinstance(instance, int | float):
        return False
    return isinstance(instance, int) or math.isfinite(instance)


def _finite_integer(checker: Any, instance: Any) -> bool:
    return _finite_number(checker, instance) and float(instance).is_integer()


@cache
def _validator(name: str) -> Any:
    try:
        import jsonschema
    except ImportError:
        raise ImportError(
            "usvnav.schemas.validate needs the jsonschema package: pip install jsonschema (or usvnav[dev])"
        ) from None
    base = jsonschema.Draft202012Validator
    checker = base.TYPE_CHECKER.redefine_many({"number": _finite_number, "integer": _finite_integer})
    strict = jsonschema.validators.extend(base, type_checker=checker)
    doc = schema(name)
    base.check_schema(doc)
    return strict(doc, format_checker=base.FORMAT_CHECKER)


__all__ = ["FORMATS", "SchemaError", "schema", "validate"]
