"""One writer per run directory: a second `usvnav train` on the same --out is refused while the first writes,
a lock left by a killed process does not block --resume, and --out never writes into a folder of other files."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from cli_helpers import run_cli
from usvnav.training.runs import LOCK, RunError, writer_lock

TRAIN = ["train", "single", "--scenario", "fig10d", "--seed", "3", "--quiet"]


def popen(*args):
    return subprocess.Popen(
        [sys.executable, "-m", "usvnav.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def wait_for(path, p, timeout=60.0):
    deadline = time.time() + timeout
    while not path.exists() and time.time() < deadline and p.poll() is None:
        time.sleep(0.02)
    assert path.exists(), "the first writer never started"


@pytest.mark.slow
def test_a_second_writer_is_refused_and_the_first_finishes_intact(tmp_path):
    run = tmp_path / "run"
    first = popen(*TRAIN, "--episodes", "1000000", "--solved-evals", "0", "--out", str(run))
    wait_for(run / "config.json", first)
    for second in (
        run_cli(*TRAIN, "--episodes", "50", "--seed", "4", "--out", str(run)),  # a new run into the same folder
        run_cli("train", "single", "--resume", str(run), "--quiet"),  # a resume while it still writes
    ):
        lines = [ln for ln in second.stderr.splitlines() if ln.strip()]
        assert second.returncode == 2 and len(lines) == 1, second.stderr
        assert "already holds a run" in lines[0] or "being written by another usvnav process" in lines[0]
    assert first.poll() is None, "the first writer stopped before the second was tried"
    first.send_signal(signal.SIGINT)  # it checkpoints and stops
    assert first.wait(timeout=120) == 130, first.stderr.read()
    episodes = [ln.split(",")[0] for ln in (run / "metrics.csv").read_text().splitlines()[1:]]
    assert episodes == [str(k) for k in range(1, len(episodes) + 1)]  # one writer's rows, each once, in order


@pytest.mark.slow
def test_a_killed_writers_lock_does_not_block_resume(tmp_path):
    run = tmp_path / "run"
    p = popen(*TRAIN, "--episodes", "1000000", "--solved-evals", "0", "--out", str(run), "--checkpoint-every", "0.1")
    wait_for(run / "checkpoint.safetensors", p)
    p.send_signal(signal.SIGKILL)
    p.wait()
    killed_at = (run / "checkpoint.safetensors").stat().st_mtime
    assert p.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    assert (run / LOCK).exists()  # the file stays; the lock on it went with the process
    r = popen("train", "single", "--resume", str(run), "--quiet", "--checkpoint-every", "0.1")  # trains on: stop it
    wait_for_output = time.time() + 60
    while not (run / "checkpoint.safetensors").stat().st_mtime > killed_at and time.time() < wait_for_output:
        time.sleep(0.05)
    assert r.poll() is None, r.stderr.read()
    r.send_signal(signal.SIGINT)
    assert r.wait(timeout=120) == 130, r.stderr.read()


def test_out_into_a_folder_of_other_files_is_refused_and_left_alone(tmp_path):
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "holiday.jpg").write_bytes(b"not a run")
    r = run_cli(*TRAIN, "--episodes", "5", "--out", str(folder))
    assert r.returncode == 2 and "holds files but no run" in r.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["holiday.jpg"]


def test_the_lock_is_exclusive_across_processes_and_released_after(tmp_path):
    run = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from pathlib import Path\n"
         "from usvnav.training.runs import writer_lock\n"
         f"with writer_lock(Path({str(run)!r}), new=True):\n    print('held', flush=True); time.sleep(30)"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunError, match="being written by another usvnav process"), writer_lock(run, new=True):
            pass
    finally:
        holder.kill()
        holder.wait()
    with writer_lock(run, new=True):  # free again once the holder is gone
        (run / "config.json").write_text("{}")
    assert (run / "config.json").exists()


def test_a_new_run_that_fails_before_writing_leaves_no_folder(tmp_path):
    run = tmp_path / "run"
    with pytest.raises(ValueError, match="boom"), writer_lock(run, new=True):
        raise ValueError("boom")
    assert not run.exists()


def test_a_full_disk_during_a_checkpoint_is_one_line_and_keeps_the_last_one(tmp_path, capsys, monkeypatch):
    """ENOSPC on the second checkpoint: one line, exit 2; the first checkpoint and the metrics rows before it
    stay as written, and the run resumes from there."""
    import errno

    from usvnav.cli import main
    from usvnav.training import checkpoint
    from usvnav.training.checkpoint import read_checkpoint

    run = tmp_path / "run"
    real, calls = checkpoint.atomic_write_bytes, {"n": 0}

    def write(path, data):
        if path.name == "checkpoint.safetensors":
            calls["n"] += 1
            if calls["n"] == 2:
                raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real(path, data)

    monkeypatch.setattr(checkpoint, "atomic_write_bytes", write)
    argv = ["train", "single", "--scenario", "fig10d", "--seed", "3", "--quiet", "--solved-evals", "0"]
    assert main([*argv, "--checkpoint-every", "0.3", "--episodes", "100000", "--out", str(run)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "No space left on device" in err[0] and "--resume" in err[0], err
    _, meta = read_checkpoint(run)
    rows = (run / "metrics.csv").read_text().splitlines()
    assert len(rows) - 1 >= meta["state"]["episodes"] > 0
    monkeypatch.setattr(checkpoint, "atomic_write_bytes", real)
    assert (
        main(["train", "single", "--resume", str(run), "--quiet", "--episodes", str(meta["state"]["episodes"] + 50)])
        == 0
    )
