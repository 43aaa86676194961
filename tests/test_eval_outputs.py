"""``usvnav eval`` and ``usvnav plot`` check every file they will write before the rollout, write only those, and
name exactly those: a formation's pair-distance figure and joint-action table too, a generalist's JSON alone."""

from __future__ import annotations

from pathlib import Path

import pytest

from training_helpers import SMALL as GENERALIST
from usvnav.cli import main
from usvnav.experiments.scenarios import scenario_config
from usvnav.training.config import resolve_config
from usvnav.training.loop import train


@pytest.fixture(scope="module")
def formation(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("runs") / "formation"
    train(scenario_config("fig12a", seed=0, episodes=30), run, progress=False)
    return run


@pytest.fixture(scope="module")
def generalist(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("runs") / "generalist"
    train(resolve_config("generalist", None, GENERALIST), run, progress=False, max_env_steps=800)
    return run


def usvnav(argv: list[str], capsys) -> tuple[int, list[str], list[str]]:
    """``usvnav ARGV`` in this process: its exit status and its lines on stdout and stderr."""
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:
        rc = int(e.code or 0)
    out, err = capsys.readouterr()
    return rc, out.splitlines(), [ln for ln in err.splitlines() if ln.strip()]


def test_a_formation_eval_checks_every_file_before_the_rollout_and_names_them(formation, tmp_path, capsys):
    """``eval RUN --json F --plot P`` of a formation also writes RUN/pair_distances.png and RUN/actions.csv: one
    that cannot be written is refused up front (nothing written, the JSON neither); otherwise the line of what was
    written names all four."""
    f, p = tmp_path / "e.json", tmp_path / "e.png"
    for name, what in (("pair_distances.png", "the pair-distance figure"), ("actions.csv", "the joint-action table")):
        (formation / name).unlink(missing_ok=True)
        (formation / name).mkdir()  # cannot be written: a folder of that name
        try:
            rc, _, err = usvnav(["eval", formation, "--json", f, "--plot", p], capsys)
        finally:
            (formation / name).rmdir()
        assert rc == 2 and err == [f"usvnav: error: cannot write {what} {formation / name}: it is a folder"], err
        assert not f.exists() and not p.exists()
    rc, out, err = usvnav(["eval", formation, "--json", f, "--plot", p], capsys)
    assert rc in (0, 1) and not err, err
    assert out[-1] == f"wrote {f}, {p}, {formation / 'pair_distances.png'} and {formation / 'actions.csv'}"
    for path in (f, p, formation / "pair_distances.png", formation / "actions.csv"):
        assert path.is_file() and path.stat().st_size > 0, path
    assert not (formation / "trajectory.png").exists() and not (formation / "eval.json").exists()


def test_plot_checks_the_eval_files_before_the_training_curve(formation, capsys):
    """``usvnav plot RUN`` writes the training curve, then the eval's files: all checked before the first."""
    (formation / "actions.csv").unlink(missing_ok=True)
    (formation / "actions.csv").mkdir()
    try:
        rc, _, err = usvnav(["plot", formation], capsys)
    finally:
        (formation / "actions.csv").rmdir()
    assert rc == 2 and err == [f"usvnav: error: cannot write the joint-action table {formation / 'actions.csv'}: "
                               "it is a folder"], err  # fmt: skip
    assert not (formation / "training_curve.png").exists() and not (formation / "eval.json").exists()
    rc, out, err = usvnav(["plot", formation], capsys)
    assert rc == 0 and not err, err
    names = ("eval.json", "trajectory.png", "pair_distances.png", "actions.csv")
    assert out[0] == f"wrote {formation / 'training_curve.png'}"
    assert out[-1] == "wrote " + ", ".join(str(formation / n) for n in names[:-1]) + f" and {formation / names[-1]}"


def test_a_generalist_eval_writes_and_names_its_json_alone(generalist, tmp_path, capsys):
    """A generalist is judged on its held-out missions: no trajectory figure is checked, written or named; a
    --plot it cannot draw is one line, before the rollout."""
    f = tmp_path / "g.json"
    rc, out, err = usvnav(["eval", generalist, "--json", f], capsys)
    assert rc in (0, 1) and not err, err
    assert out[-1] == f"wrote {f}" and f.is_file()
    rc, out, err = usvnav(["eval", generalist], capsys)
    assert rc in (0, 1) and not err and out[-1] == f"wrote {generalist / 'eval.json'}", (out, err)
    assert not list(generalist.glob("*.png")) and not list(tmp_path.glob("*.png"))
    p = tmp_path / "g.png"
    rc, _, err = usvnav(["eval", generalist, "--json", tmp_path / "h.json", "--plot", p], capsys)
    assert rc == 2 and len(err) == 1 and err[0].startswith(f"usvnav: error: --plot {p}: {generalist} is a generalist "
                                                           "run"), err  # fmt: skip
    assert not p.exists() and not (tmp_path / "h.json").exists()


def test_a_report_copies_its_figures_through_the_one_writer(formation, tmp_path, monkeypatch):
    """``usvnav reproduce`` copies each run's figures into OUT/figures through :mod:`usvnav.io`: a full disk is one
    WriteError naming the copy and leaves no file (no truncated PNG, no temporary); a figure missing is one line."""
    import errno
    import os

    import usvnav.io as uio
    from usvnav.experiments.reproduce import copy_figure

    src, dst = formation / "pair_distances.png", tmp_path / "figures" / "fig12a-pairs.png"
    if not src.is_file():
        assert usvnav_eval(formation) in (0, 1)
    real = uio._write_temp

    def full(path: Path, data: bytes) -> str:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(uio, "_write_temp", full)
    with pytest.raises(uio.WriteError, match=f"^cannot write {dst}: no space left on the device$"):
        copy_figure(src, dst)
    assert not dst.exists() and not [n for n in os.listdir(dst.parent) if n.endswith(".tmp")]
    monkeypatch.setattr(uio, "_write_temp", real)
    copy_figure(src, dst)
    assert dst.read_bytes() == src.read_bytes()
    with pytest.raises(ValueError, match=f"^cannot read {tmp_path / 'gone.png'}: no such file or folder$"):
        copy_figure(tmp_path / "gone.png", dst)


def usvnav_eval(run: Path) -> int:
    return main(["eval", str(run)])
