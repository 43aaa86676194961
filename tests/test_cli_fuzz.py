"""Hostile numbers on every numeric flag of every subcommand: one line and exit 2 (or a normal exit), never a
traceback, a raw library message or a leaked warning; and --help documents every flag."""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import tempfile
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from usvnav.cli import build_parser, main

HAS_LANDMASK = importlib.util.find_spec("roaring_landmask") is not None
HOSTILE = ["nan", "inf", "-inf", "0", "-1", "-0.0", "1e-300", "1e20", "1e308", "1" + "0" * 30, "2.5"]
BUDGETS = {"--episodes", "--steps"}
"""Flags whose huge valid values are honest budgets (the run would train that long): drawn without 10**30."""


def base_argv(cmd: str, tmp: Path) -> list[str]:
    out = str(tmp / "out")
    return {
        "train single": ["train", "single", "--scenario", "fig10d", "--episodes", "2", "--quiet", "--out", out],
        "train formation": ["train", "formation", "--scenario", "fig14a", "--episodes", "2", "--quiet", "--out", out],
        "train generalist": ["train", "generalist", "--train-maps", "2", "--eval-maps", "1", "--eval-missions", "4",
                             "--steps", "1024", "--envs", "32", "--quiet", "--out", out],
        "plan": ["plan", "fmm", "--map", "simple", "--json", str(tmp / "p.json")],
        "bench": ["bench", "paper", "--n", "2", "--methods", "fmm", "--out", out],
        "maps build": ["maps", "build", "x", "--bbox", "50.77", "50.84", "-1.16", "-1.05", "--size", "120",
                       "--start", "50.78", "-1.12", "0", "--goal", "50.82", "-1.10", "--out", out],
    }[cmd]  # fmt: skip


def numeric_flags(cmd: str) -> list[tuple[str, int]]:
    parser: argparse.ArgumentParser = build_parser()
    for word in cmd.split():
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[word]
    out = []
    for a in parser._actions:
        name = getattr(a.type, "__name__", "")
        if a.option_strings and a.type is not None and name not in ("Path", "str"):
            out.append((a.option_strings[-1], a.nargs if isinstance(a.nargs, int) else 1))
    return out


def run(argv: list[str]) -> tuple[int, list[str], str]:
    err = io.StringIO()
    with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stderr(err):
        warnings.simplefilter("always")
        with contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main(argv)
            except SystemExit as e:
                rc = int(e.code or 0)
    text = err.getvalue() + "".join(str(w.message) for w in caught)
    return rc, [ln for ln in err.getvalue().splitlines() if ln.strip()], text


@pytest.mark.slow
@pytest.mark.parametrize(
    "cmd, examples",
    [
        ("train single", 120),
        ("train formation", 80),
        ("train generalist", 30),
        ("plan", 60),
        ("bench", 20),
        pytest.param("maps build", 25, marks=pytest.mark.skipif(not HAS_LANDMASK, reason="needs roaring-landmask")),
    ],
)
def test_hostile_numbers_give_one_line_never_a_traceback(cmd, examples):
    flags = numeric_flags(cmd)
    assert flags

    @settings(max_examples=examples, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
    @given(st.sampled_from(flags), st.sampled_from(HOSTILE))
    def check(flag_nargs, value):
        flag, nargs = flag_nargs
        if flag in BUDGETS and value == HOSTILE[-2]:
            value = "3"
        with tempfile.TemporaryDirectory() as d:
            argv = base_argv(cmd, Path(d))
            if flag in argv:
                i = argv.index(flag)
                del argv[i : i + 1 + nargs]
            rc, lines, text = run([*argv, flag, *([value] * nargs)])
        assert rc in (0, 1, 2, 3), (flag, value, rc, text)
        if rc == 2:
            assert len(lines) == 1 and lines[0].startswith("usvnav: error: "), (flag, value, text)
            assert "Maximum allowed" not in lines[0] and "ssize_t" not in lines[0], (flag, value, lines)
        assert "Traceback" not in text and "Warning" not in text, (flag, value, text)

    check()


def test_help_documents_every_flag():
    def walk(parser, prefix):
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                for name, sub in a.choices.items():
                    yield from walk(sub, [*prefix, name])
            elif not isinstance(a, argparse._HelpAction):
                yield " ".join(prefix), (a.option_strings or [a.dest])[-1], a.help

    missing = [f"{cmd} {flag}" for cmd, flag, text in walk(build_parser(), []) if not text]
    assert not missing, missing
