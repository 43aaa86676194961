"""``usvnav bench`` refuses what it cannot honour before any work, in one line with exit status 2: no method
(``--methods ,``), ``--maps`` on a suite of fixed maps, an ``--out`` that is a file or cannot be written. Its
results.json and RESULTS.md are written as one unit, strict JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import usvnav.experiments.bench as B
from usvnav.cli import main
from usvnav.cli.experiments import bench_methods


@pytest.fixture
def no_work(monkeypatch):
    """The bench's first piece of work (loading the suite's maps) fails the test if it is reached."""

    def work(*args, **kwargs):
        raise AssertionError("the bench started working before refusing")

    monkeypatch.setattr(B, "suite_maps", work)


def run(argv: list[str], capsys) -> tuple[int, list[str]]:
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = int(e.code or 0)
    return rc, [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]


def test_bad_options_are_one_line_before_any_work(tmp_path, capsys, no_work):
    afile = tmp_path / "afile"
    afile.write_text("mine")
    out = str(tmp_path / "o")
    cases = [
        (["paper", "--methods", ",", "--out", out], "--methods ',' names no method; give one or more of rl,"),
        (["paper", "--methods", " , ,", "--out", out], "names no method"),
        (["paper", "--methods", "fmm,nope", "--out", out], "unknown method(s) nope; known: rl, rl-lookahead"),
        (
            ["paper", "--maps", "X", "--out", out],
            "--maps: bench paper runs its own fixed maps; --maps adds maps to the harbours suite only",
        ),
        (["generated", "--maps", "--out", out], "bench generated runs its own fixed maps"),
        (["paper", "--methods", "fmm", "--out", str(afile)], f"--out {afile} is a file, not a folder"),
        (
            ["paper", "--methods", "fmm", "--out", str(afile / "sub")],
            f"cannot write bench results {afile / 'sub' / 'results.json'}: a part of the path is a file",
        ),
    ]
    for argv, expected in cases:
        rc, lines = run(["bench", *argv], capsys)
        assert rc == 2 and len(lines) == 1 and lines[0].startswith("usvnav: error: "), (argv, lines)
        assert expected in lines[0], (argv, lines)
    assert not (tmp_path / "o").exists() and afile.read_text() == "mine"


def test_the_methods_flag():
    assert bench_methods(None, ("fmm", "astar")) == ["fmm", "astar"]
    assert bench_methods(" fmm, astar,fmm,", ()) == ["fmm", "astar"]  # each once, in the order given


def test_the_api_refuses_the_same_before_any_work(tmp_path, no_work):
    afile = tmp_path / "afile"
    afile.write_text("")
    for kwargs, expected in (
        ({"methods": []}, "at least one method"),
        ({"methods": ["fmm", "fmm"]}, "named twice"),
        ({"methods": ["nope"]}, "unknown method"),
        ({"extra_maps": ["X"]}, "runs its own fixed maps"),
        ({"out": afile}, "is a file, not a folder"),
    ):
        args = {"suite": "paper", "n": 1, "methods": ["fmm"], "policy": None, "out": tmp_path / "o", **kwargs}
        with pytest.raises(ValueError, match=expected):
            B.bench(**args)
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_results_and_their_table_are_written_together(tmp_path, capsys):
    out = tmp_path / "o"
    rc, lines = run(["bench", "paper", "--n", "1", "--methods", "fmm", "--out", str(out)], capsys)
    assert rc == 0, lines

    def no_constant(name: str) -> None:
        raise AssertionError(f"results.json holds {name}")

    results = json.loads((out / "results.json").read_text(), parse_constant=no_constant)
    assert list(results["summary"]) == ["fmm"] and results["n"] == 1
    table = (out / "RESULTS.md").read_text()
    assert table.startswith("# usvnav bench paper (n = 1, seed 0)") and "| fmm | 1 |" in table
    assert sorted(p.name for p in Path(out).iterdir()) == ["RESULTS.md", "bench.png", "results.json"]  # no temp
