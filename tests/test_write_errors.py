"""Every writer of usvnav under the file system's refusals: read-only (EROFS), disk full (ENOSPC), name too long
(ENAMETOOLONG) and an I/O error (EIO), injected where the one writer (:mod:`usvnav.io`) meets the disk. Each is
one line naming the file and the cause, exit status 2, no partial file, no temporary file and no file without
its sidecar; a file that existed before is left as it was."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest

import usvnav.io as uio
from usvnav.cli import main
from usvnav.maps import OccupancyGrid, Scenario, load_map_file, save_npy, save_png

CAUSES = {
    errno.EROFS: "read-only file system",
    errno.ENOSPC: "no space left",
    errno.ENAMETOOLONG: "file name too long",
    errno.EIO: "input/output error",
}


@pytest.fixture(scope="module")
def small_map(tmp_path_factory) -> Path:
    """A 60 x 60 px map with one island and its own mission (a sidecar), quick for every planner."""
    occ = np.zeros((60, 60), bool)
    occ[25:35, 25:35] = True
    path = tmp_path_factory.mktemp("maps") / "isle.npy"
    save_npy(OccupancyGrid(occ, "isle", Scenario((8.0, 8.0, 0.0), (52.0, 52.0), 5.0)), path)
    return path


def failing_writes(monkeypatch, code: int, after: int = 0) -> list[str]:
    """Make the writer's temporary files fail with ``code`` from the ``after``-th on (0: every one)."""
    calls: list[str] = []
    real = uio._write_temp

    def write(path: Path, data: bytes) -> str:
        calls.append(path.name)
        if len(calls) > after:
            raise OSError(code, os.strerror(code))
        return real(path, data)

    monkeypatch.setattr(uio, "_write_temp", write)
    return calls


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") or p.suffix == ".tmp")


@pytest.fixture(scope="module")
def plan_file(small_map, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("plans") / "r.json"
    assert main(["plan", "fmm", "--map", str(small_map), "--json", str(path)]) == 0
    return path


WRITERS = {
    "plan --json": lambda m, out: ["plan", "fmm", "--map", str(m), "--json", str(out / "r.json")],
    "plan --plot": lambda m, out: ["plan", "fmm", "--map", str(m), "--plot", str(out / "r.png")],
    "plan --export-csv": lambda m, out: ["plan", "fmm", "--map", str(m), "--export-csv", str(out / "r.csv")],
    "maps show --png": lambda m, out: ["maps", "show", str(m), "--png", str(out / "c.png")],
    "maps show --npy": lambda m, out: ["maps", "show", str(m), "--npy", str(out / "c.npy")],
    "maps show --figure": lambda m, out: ["maps", "show", str(m), "--figure", str(out / "c.png")],
}


@pytest.mark.parametrize("code", list(CAUSES))
@pytest.mark.parametrize("writer", list(WRITERS))
def test_a_refused_write_is_one_line_exit_2_and_leaves_nothing(writer, code, small_map, tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    out.mkdir()
    failing_writes(monkeypatch, code)
    assert main(WRITERS[writer](small_map, out)) == 2
    line = one_error_line(capsys)
    assert line.startswith("usvnav: error: cannot write ") and str(out) in line and CAUSES[code] in line, line
    assert list(out.iterdir()) == []  # no partial file, no temporary file, no sidecar alone


@pytest.mark.parametrize("code", list(CAUSES))
def test_an_export_of_a_plan_file_refused_is_one_line(code, plan_file, tmp_path, monkeypatch, capsys):
    failing_writes(monkeypatch, code)
    assert main(["export", str(plan_file), "--csv", str(tmp_path / "r.csv")]) == 2
    assert CAUSES[code] in one_error_line(capsys)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EIO])
def test_a_map_and_its_sidecar_are_written_both_or_neither(code, small_map, tmp_path, monkeypatch, capsys):
    """The disk fills between the map and its sidecar: neither is written (``maps show`` once left a c.png
    without its c.json, losing the map's mission)."""
    out = tmp_path / "out"
    out.mkdir()
    calls = failing_writes(monkeypatch, code, after=1)
    assert main(["maps", "show", str(small_map), "--png", str(out / "c.png")]) == 2
    assert calls == ["c.png", "c.json"]
    assert "c.json" in one_error_line(capsys)
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("links", [True, False])
def test_a_failed_rewrite_leaves_the_old_map_and_sidecar(links, small_map, tmp_path, monkeypatch):
    """Both files existed: a rename that fails half-way puts the first one back (both old, never one of each),
    also on a file system without hard links (the old version is then kept as a copy)."""
    if not links:

        def no_link(src, dst):
            raise OSError(errno.EMLINK, os.strerror(errno.EMLINK))

        monkeypatch.setattr(os, "link", no_link)
    grid = load_map_file(small_map)
    old = tmp_path / "c.png"
    save_png(grid, old)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert set(before) == {"c.png", "c.json"}
    moved = OccupancyGrid(grid.occ, "isle", Scenario((9.0, 9.0, 0.0), (50.0, 50.0), 4.0))
    real = os.replace
    seen: list[str] = []

    def replace(src, dst):
        seen.append(Path(dst).name)
        if Path(dst).name == "c.json":
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(uio.WriteError, match="c.json: input/output error"):
        save_png(moved, old)
    monkeypatch.setattr(os, "replace", real)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert load_map_file(old).scenario == grid.scenario


def test_output_paths_are_checked_before_the_work(small_map, tmp_path, monkeypatch, capsys):
    """A folder named as the file, a name too long and an unknown figure format: refused before planning."""
    import usvnav.api as api

    def no_planning(*a, **k):
        raise AssertionError("planned before the output was checked")

    monkeypatch.setattr(api, "plan", no_planning)
    cases = {
        ("--json", str(tmp_path)): "it is a folder",
        ("--json", str(tmp_path / ("a" * 300 + ".json"))): "file name too long",
        ("--plot", str(tmp_path / "r.txt")): "a figure is one of",
        ("--export-gpx", str(small_map / "r.gpx")): "not a folder",
    }
    for (flag, path), words in cases.items():
        assert main(["plan", "fmm", "--map", str(small_map), flag, path]) == 2
        assert words in one_error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_read_only_folder_is_refused_before_the_work(small_map, tmp_path, capsys):
    if os.geteuid() == 0:  # root writes through a folder's mode: the injected EROFS above stands in for it
        ro = Path("/proc/usvnav-test")
    else:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
    assert main(["maps", "show", str(small_map), "--png", str(ro / "c.png")]) == 2
    assert "cannot write --png" in one_error_line(capsys)


def test_strict_json_has_null_where_a_value_does_not_exist(tmp_path):
    path = tmp_path / "x.json"
    uio.atomic_write_json(path, {"a": float("nan"), "b": [1.0, float("inf")], "c": np.float32(2.5), "d": (1, 2)})

    def refuse(name: str) -> None:
        raise ValueError(name)

    assert json.loads(path.read_text(), parse_constant=refuse) == {"a": None, "b": [1.0, None], "c": 2.5, "d": [1, 2]}
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS])
def test_a_bench_whose_results_cannot_be_written_leaves_neither_file(code, tmp_path, monkeypatch, capsys):
    """results.json and RESULTS.md are one unit: the disk filling on the second leaves neither."""
    out = tmp_path / "bench"
    calls = failing_writes(monkeypatch, code, after=1)
    assert main(["bench", "paper", "--n", "1", "--methods", "fmm", "--out", str(out)]) == 2
    assert "results.json" in calls and "RESULTS.md" in calls
    assert CAUSES[code] in one_error_line(capsys)
    assert not (out / "results.json").exists() and not (out / "RESULTS.md").exists()
    assert leftovers(out) == [] if out.exists() else True
