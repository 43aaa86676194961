"""A run's metrics.csv edited by hand or cut short: --resume and plot name the file and line, before training."""

from __future__ import annotations

import pytest

from cli_helpers import one_line, run_cli


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    run = tmp_path_factory.mktemp("m") / "run"
    r = run_cli("train", "single", "--scenario", "fig10d", "--episodes", "60", "--solved-evals", "0", "--quiet",
                "--out", str(run))  # fmt: skip
    assert r.returncode == 0, r.stderr
    return run


def copy_run(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst


@pytest.mark.parametrize(
    "edit, needle",
    [
        (
            lambda lines: lines.__setitem__(3, lines[3].replace(lines[3].split(",")[2], "abc", 1)),
            "metrics.csv:4: not a number",
        ),
        (lambda lines: lines.__setitem__(5, "5,1,0.0,0,0"), "metrics.csv:6: expected 6"),
        (lambda lines: lines.__setitem__(2, "7," + lines[2].split(",", 1)[1]), "metrics.csv:3: episode 7 where 2"),
        (lambda lines: lines.__setitem__(0, "episode,steps"), "metrics.csv:1: the header must be"),
        (lambda lines: lines.__delitem__(slice(10, None)), "has 9 episode rows, the run's checkpoint expects"),
    ],
)
def test_resume_names_the_bad_line_before_training(trained, tmp_path, edit, needle):
    run = copy_run(trained, tmp_path / "run")
    path = run / "metrics.csv"
    lines = path.read_text().splitlines()
    edit(lines)
    path.write_text("\n".join(lines) + "\n")
    before = path.read_bytes()
    assert needle in one_line(run_cli("train", "single", "--resume", str(run), "--episodes", "200", "--quiet"))
    assert path.read_bytes() == before  # nothing trained, nothing rewritten


def test_plot_on_an_empty_or_headerless_file_is_one_line(trained, tmp_path):
    run = copy_run(trained, tmp_path / "run")
    (run / "metrics.csv").write_text("")
    assert "is empty: it has no header" in one_line(run_cli("plot", str(run)))
    (run / "metrics.csv").write_text("1,3,0.5,0,1,0.01\n")
    assert "metrics.csv:1: the header must be" in one_line(run_cli("plot", str(run)))
