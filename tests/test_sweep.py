"""``usvnav sweep`` on Ray: the grid, bad input, a local Ray that gives the serial runs' numbers bit for bit and
skips finished trials, a real two-node cluster on localhost that loses a worker mid-trial, trials larger than the
cluster refused up front, and SIGINT / SIGTERM / SIGKILL that leave no Ray process behind."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shlex
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from usvnav.experiments.sweep import SweepConfig, SweepError, parse_seeds, parse_set, sweep, trial_pid
from usvnav.stats import iqm, iqm_interval
from usvnav.training.loop import train

ray = pytest.importorskip("ray")
BIN = Path(sys.executable).parent


def cli(*argv, **kw):
    return subprocess.run([sys.executable, "-m", "usvnav.cli", *argv], capture_output=True, text=True, **kw)


def read_rows(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open() as f:
        return list(csv.DictReader(f))


def serial_policy(tmp: Path, scenario: str, seed: int) -> bytes:
    """What ``usvnav train --scenario S --seed N`` trains, in this process."""
    from usvnav.experiments.scenarios import scenario_config

    run = tmp / f"serial-{scenario}-{seed}"
    train(scenario_config(scenario, seed=seed), run, progress=False)
    return (run / "policy.safetensors").read_bytes()


def test_seeds_and_settings_parse():
    assert parse_seeds("0-3") == (0, 1, 2, 3) and parse_seeds("5,1,1,2-3") == (5, 1, 2, 3)
    assert parse_set("lr=0.001,0.01") == ("lr", (0.001, 0.01))
    assert parse_set("random-start=true,false") == ("random_start", (True, False))
    assert parse_set("hidden=12") == ("hidden", (12,)) and parse_set("mode=fixed") == ("mode", ("fixed",))
    for bad in ("", "a-b", "3-x", "-1"):
        with pytest.raises(SweepError):
            parse_seeds(bad)
    for bad in ("lr", "=1", "lr="):
        with pytest.raises(SweepError):
            parse_set(bad)


def test_a_sweep_is_scenarios_times_settings_times_seeds():
    cfg = SweepConfig(("fig10a", "fig10d"), (0, 1, 2), (("lr", (1e-3, 2e-3)), ("n_step", (1, 3))))
    trials = cfg.trials()
    assert len(trials) == 2 * 4 * 3 and len({t.path for t in trials}) == 24
    t = trials[5]
    assert (t.scenario, t.seed, t.label) == ("fig10a", 2, "lr=0.001;n_step=3")
    c = t.config()
    assert c.seed == 2 and c.dqn.lr == 1e-3 and c.n_step == 3 and c.map == "simple"
    with pytest.raises(SweepError, match="unknown scenario"):
        SweepConfig(("fig99",), (0,))


def test_a_sweep_file_is_the_flags_in_toml(tmp_path):
    from usvnav.experiments.sweep import read_sweep_file

    f = tmp_path / "sweep.toml"
    f.write_text('scenarios = ["fig10c"]\nseeds = "0-2"\nepisodes = 500\n[set]\nlr = [0.0005, 0.001]\nn-step = [3]\n')
    cfg = SweepConfig.from_mapping(read_sweep_file(f))
    assert cfg == SweepConfig(("fig10c",), (0, 1, 2), (("lr", (0.0005, 0.001)), ("n_step", (3,))), episodes=500)
    assert len(cfg.trials()) == 6 and cfg.trials()[0].config().episodes == 500
    assert SweepConfig.from_mapping({}) == SweepConfig()  # the flags' defaults: Fig. 10(a)-(d), seeds 0-9
    assert SweepConfig().seeds == tuple(range(10)) and SweepConfig().scenarios[-1] == "fig10d"
    for bad, expected in (({"seed": [0]}, "unknown key"), ({"seeds": [-1]}, "seeds"), ({"set": {"lr": 1}}, "set"),
                          ({"episodes": "many"}, "episodes")):  # fmt: skip
        with pytest.raises(SweepError, match=expected):
            SweepConfig.from_mapping(bad)
    f.write_text('out = "from-file"\nscenario = ["fig10c"]\n')
    r = cli("sweep", "--config", str(f))
    assert r.returncode == 2 and "unknown key(s) scenario" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    f.write_text("scenarios = [\n")
    r = cli("sweep", "--config", str(f), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "not TOML" in r.stderr
    r = cli("sweep", "--scenarios", "fig10a")
    assert r.returncode == 2 and "--out SWEEP is required" in r.stderr
    from usvnav.experiments.sweep import merge_settings

    merged = merge_settings({"n-step": [1, 3], "lr": [0.001]}, ["n_step=5", "hidden-size=8"])
    assert merged == {"n_step": [5], "lr": [0.001], "hidden_size": [8]}  # the flag replaced the file's n-step


def run_main(argv: list[str], capsys) -> tuple[int, list[str]]:
    """``usvnav ARGV`` in this process: its exit status and the lines it wrote to stderr."""
    from usvnav.cli import main

    try:
        rc = main(argv)
    except SystemExit as e:
        rc = int(e.code or 0)
    return rc, [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]


BAD_FILES = [
    ("episodes = 9999999999999999", "episodes = 9999999999999999: must be a number of episodes from 1 to 100000000"),
    ("episodes = 0", "episodes = 0: must be a number of episodes from 1"),
    ("episodes = 5.5", "episodes = 5.5: must be an integer"),
    ("episodes = true", "episodes = true: must be an integer"),
    ('episodes = "5"', "episodes = '5': must be an integer"),
    ("cpus_per_trial = 2000", "cpus_per_trial = 2000: must be a number of CPUs from 1 to 1024"),
    ("retries = -1", "retries = -1: must be a number of retries from 0 to 100"),
    ("checkpoint_every = 0", "checkpoint_every = 0: must be a positive number"),
    ("checkpoint_every = inf", "checkpoint_every = inf: must be a number"),
    ("checkpoint_every = nan", "checkpoint_every = nan: must be a number"),
    ('checkpoint_every = "x"', "checkpoint_every = 'x': must be a number"),
    ("scenarios = [1]", "scenarios must be a list of scenario names"),
    ('seeds = "0-99999999999"', "more than 100,000 seeds"),
    ("seeds = [-1]", "seeds must be non-negative integers"),
    ("address = 5", "address = 5: must be text"),
    ("bogus = 1", "unknown key(s) bogus; known: address, checkpoint_every"),
    ("[set]\nlr = [[1]]", "set.lr: each value must be a number"),
    ("[set]\nlr = [0.1, 0.1]", "--set lr: the value 0.1 is given twice"),
]


@pytest.mark.parametrize("line, expected", BAD_FILES, ids=[b for b, _ in BAD_FILES])
def test_every_value_of_a_sweep_file_is_checked_as_its_flag(tmp_path, capsys, line, expected):
    """The same validators as the flags (a flag caps --episodes at 1e8: so does the file), one line naming the file
    and the key, exit 2, nothing written."""
    f = tmp_path / "sweep.toml"
    good = {"out": f'"{tmp_path / "sw"}"', "scenarios": '["fig10a"]', "seeds": '"0"'}
    f.write_text("".join(f"{k} = {v}\n" for k, v in good.items() if not line.startswith(k)) + line + "\n")
    rc, lines = run_main(["sweep", "--config", str(f)], capsys)
    assert rc == 2 and len(lines) == 1 and expected in lines[0], lines
    if "set" not in line and "seeds" not in line and "scenarios" not in line:
        assert lines[0].startswith(f"usvnav: error: --config {f}: "), lines
    assert not (tmp_path / "sw").exists()


def test_iqm_and_its_interval():
    x = np.array([1.0, 2.0, 3.0, 4.0, 100.0, 5.0, 6.0, 7.0])  # the middle half: 3, 4, 5, 6
    assert iqm(x) == pytest.approx(4.5)
    low, high = iqm_interval(x)
    assert low <= 4.5 <= high and high < 100
    assert iqm_interval(np.array([3.0, 3.0])) == (3.0, 3.0)


def test_sweep_errors_are_one_line_and_exit_2(tmp_path):
    code = "import sys; sys.modules['ray'] = None; from usvnav.cli import main; sys.exit(main(sys.argv[1:]))"
    r = subprocess.run(
        [sys.executable, "-c", code, "sweep", "--out", str(tmp_path / "s"), "--seeds", "0"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "pip install 'usvnav[sweep]'" in r.stderr and len(r.stderr.splitlines()) == 1
    assert not (tmp_path / "s").exists()
    cases = [
        (["--scenarios", "fig99"], "unknown scenario"),
        (["--seeds", "x"], "--seeds"),
        (["--set", "lr"], "--set"),
        (["--set", "no_such_setting=1"], "no_such_setting"),
        (["--set", "lr=-1"], "lr"),
    ]
    for extra, expected in cases:
        r = cli("sweep", "--out", str(tmp_path / "s"), "--seeds", "0", "--scenarios", "fig10a", *extra)
        assert r.returncode == 2 and expected in r.stderr and "Traceback" not in r.stderr, (extra, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "s").exists()  # nothing written before the sweep is known to be valid
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    r = cli("sweep", "--out", str(tmp_path / "busy"), "--seeds", "0", "--scenarios", "fig10a")
    assert r.returncode == 2 and "holds other files" in r.stderr
    assert (tmp_path / "busy" / "notes.txt").read_text() == "mine"


def test_a_local_sweep_gives_the_serial_runs_and_skips_what_finished(tmp_path):
    out = tmp_path / "sweep"
    cfg = SweepConfig(("fig10a", "fig10d"), (0,))
    try:
        rows = sweep(cfg, out, progress=False, log=lambda m: None)
    finally:
        ray.shutdown()
    assert [(r["scenario"], r["seed"]) for r in rows] == [("fig10a", 0), ("fig10d", 0)]
    on_disk = read_rows(out)
    assert [(r["scenario"], r["seed"], r["solved"], r["attempts"]) for r in on_disk] == [
        ("fig10a", "0", "True", "1"),
        ("fig10d", "0", "True", "1"),
    ]
    trial = out / "trials" / "fig10d" / "default" / "seed0"
    assert (trial / "policy.safetensors").read_bytes() == serial_policy(tmp_path, "fig10d", 0)
    assert json.loads((trial / "eval.json").read_text())["success"]
    summary = (out / "summary.md").read_text()
    assert "| fig10d | default | 1 | 1/1 (21%-100%) | 1/1 (21%-100%) |" in summary
    assert (out / "profiles.png").is_file()
    mtime = (trial / "policy.safetensors").stat().st_mtime_ns
    said = []
    again = sweep(cfg, out, progress=False, log=said.append)  # nothing left to run: Ray is not even started
    assert said == ["sweep: 2 trials, 2 finished earlier, 0 to run"] and not ray.is_initialized()
    assert again == rows and (trial / "policy.safetensors").stat().st_mtime_ns == mtime
    with pytest.raises(SweepError, match="another sweep"):
        sweep(SweepConfig(("fig10a",), (1,)), out, progress=False)


def _ray_env(temp: str) -> dict[str, str]:
    """The environment of a sweep whose local Ray keeps its files (and so its processes' command lines) in
    ``temp``: apart from any other Ray on the machine."""
    return {**os.environ, "RAY_TMPDIR": temp, "RAY_USAGE_STATS_ENABLED": "0"}


def test_a_trial_larger_than_the_local_cluster_is_refused_before_ray_starts(tmp_path):
    """--cpus-per-trial beyond the local Ray's CPUs used to print "1 to run" and wait forever: one line, exit 2,
    in seconds, Ray never started (nothing in its temp dir, no process of it), nothing written. The file's key
    alike."""
    cpus = max(64, (os.cpu_count() or 1) + 1)
    temp = tempfile.mkdtemp(prefix="rt", dir="/tmp")
    toml = tmp_path / "sweep.toml"
    toml.write_text(f'scenarios = ["fig10a"]\nseeds = "0"\nepisodes = 5\ncpus_per_trial = {cpus}\n')
    try:
        for extra in (["--cpus-per-trial", str(cpus), "--scenarios", "fig10a", "--seeds", "0", "--episodes", "5"],
                      ["--config", str(toml)]):  # fmt: skip
            t0 = time.monotonic()
            r = cli("sweep", "--out", str(tmp_path / "sw"), *extra, env=_ray_env(temp), timeout=60)
            took = time.monotonic() - t0
            lines = r.stderr.strip().splitlines()
            assert r.returncode == 2 and len(lines) == 1, r.stderr
            assert f"--cpus-per-trial {cpus} asks more than the {os.cpu_count()} CPUs of the local Ray" in lines[0]
            assert took < 10, took
            assert not os.listdir(temp) and not _processes_under(temp)
            assert not (tmp_path / "sw").exists()
    finally:
        subprocess.run(["rm", "-rf", temp], check=False)


def test_resources_are_checked_per_node():
    from usvnav.experiments.sweep import check_resources

    two = [{"CPU": 1.0}, {"CPU": 1.0}]
    check_resources(SweepConfig(("fig10a",), (0,), cpus_per_trial=1), two, "the Ray cluster at x")
    with pytest.raises(SweepError, match=r"--cpus-per-trial 3 asks more than the 2 CPUs of the Ray cluster at x$"):
        check_resources(SweepConfig(("fig10a",), (0,), cpus_per_trial=3), two, "the Ray cluster at x")
    with pytest.raises(SweepError, match="more than the 1 CPU of the largest node of the Ray cluster at x"):
        check_resources(SweepConfig(("fig10a",), (0,), cpus_per_trial=2), two, "the Ray cluster at x")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _processes_under(marker: str) -> list[int]:
    """The processes whose command line holds ``marker``, and all their descendants (Ray's workers and agents
    rename themselves ``ray::...``, so they are found through their parents)."""
    children: dict[int, list[int]] = {}
    found = []
    for entry in Path("/proc").iterdir():  # not ps: it cuts command lines to the terminal's width
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue  # gone meanwhile
        children.setdefault(ppid, []).append(int(entry.name))
        if marker in cmdline and int(entry.name) != os.getpid():
            found.append(int(entry.name))
    out, todo = set(), list(found)
    while todo:
        pid = todo.pop()
        if pid not in out:
            out.add(pid)
            todo += children.get(pid, [])
    return sorted(out)


@pytest.fixture(scope="module")
def two_node_cluster():
    """``ray start --head`` and a second node, 1 CPU each, on localhost, in a temp dir of their own; afterwards
    exactly their processes are killed (``ray stop`` would stop every Ray on the machine)."""
    import tempfile

    port = _free_port()
    temp = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # short: Ray's socket paths must fit in 107 bytes
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    ray_bin = str(BIN / "ray")
    head = [ray_bin, "start", "--head", "--port", str(port), "--num-cpus", "1", "--include-dashboard", "false",
            "--temp-dir", temp]  # fmt: skip
    node = [ray_bin, "start", "--address", f"127.0.0.1:{port}", "--num-cpus", "1"]
    try:
        for argv in (head, node):
            subprocess.run(argv, check=True, capture_output=True, env=env, timeout=120)
        yield f"127.0.0.1:{port}"
    finally:
        for pid in _processes_under(temp):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        subprocess.run(["rm", "-rf", temp], check=False)


def test_a_two_node_cluster_loses_a_worker_and_the_sweep_still_completes(tmp_path, two_node_cluster):
    """Two trials of fig10c (about 5 s each), one per node; once both have written a checkpoint their workers are
    killed (SIGKILL). Ray reruns them, they resume from their checkpoints, and every trial ends exactly once with
    the weights the serial run of its seed trains."""
    out = tmp_path / "sweep"
    argv = [sys.executable, "-m", "usvnav.cli", "sweep", "--out", str(out), "--scenarios", "fig10c", "--seeds", "0-1",
            "--address", two_node_cluster, "--checkpoint-every", "0.3", "--quiet"]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = [out / "trials" / "fig10c" / "default" / f"seed{s}" for s in (0, 1)]
    killed: list[int] = []
    deadline = time.monotonic() + 120
    while not killed and time.monotonic() < deadline and proc.poll() is None:
        if all((r / "checkpoint.safetensors").is_file() for r in runs):
            pids = [trial_pid(r) for r in runs]  # this cluster's workers, whatever else runs on the machine
            for pid in pids:
                os.kill(pid, signal.SIGKILL)
            killed = pids
        time.sleep(0.05)
    stdout, stderr = proc.communicate(timeout=300)
    assert killed, f"the trials ended before both had checkpoints: {stdout}{stderr}"
    assert proc.returncode == 0, stderr
    rows = read_rows(out)
    assert sorted((r["scenario"], r["seed"], r["attempts"]) for r in rows) == [
        ("fig10c", "0", "2"),
        ("fig10c", "1", "2"),
    ]
    for pid in killed:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    for s in (0, 1):
        trial = out / "trials" / "fig10c" / "default" / f"seed{s}"
        assert (trial / "policy.safetensors").read_bytes() == serial_policy(tmp_path, "fig10c", s), s


def test_a_trial_larger_than_every_node_of_a_cluster_is_refused(tmp_path, two_node_cluster):
    """Two nodes of 1 CPU: a trial of 2 CPUs fits the cluster's sum but no node (Ray would wait forever), 3 fits
    neither; each refused in one line, exit 2, before anything is written, the cluster left running."""
    for cpus, expected in (("2", "asks more than the 1 CPU of the largest node of the Ray cluster at"),
                           ("3", "asks more than the 2 CPUs of the Ray cluster at")):  # fmt: skip
        r = cli("sweep", "--out", str(tmp_path / "sw"), "--scenarios", "fig10a", "--seeds", "0", "--address",
                two_node_cluster, "--cpus-per-trial", cpus, "--quiet", timeout=120)  # fmt: skip
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and expected in lines[-1] and "Traceback" not in r.stderr, r.stderr
        assert not (tmp_path / "sw").exists()
    ray_bin = str(BIN / "ray")
    status = subprocess.run([ray_bin, "status", "--address", two_node_cluster], capture_output=True, text=True,
                            timeout=120)  # fmt: skip
    assert status.returncode == 0, status.stderr


def _descendants(root: int) -> set[tuple[int, str]]:
    """Every descendant of ``root`` as (pid, start time): a pid reused later is not mistaken for one of them."""
    kids: dict[int, list[tuple[int, str]]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue
            kids.setdefault(int(fields[1]), []).append((int(entry.name), fields[19]))
    out: set[tuple[int, str]] = set()
    todo = [root]
    while todo:
        for child in kids.get(todo.pop(), []):
            out.add(child)
            todo.append(child[0])
    return out


def _still_running(procs: set[tuple[int, str]]) -> list[str]:
    """Those of ``procs`` still running (a zombie is not), with their command lines."""
    left = []
    for pid, started in procs:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, IndexError):
            continue
        if fields[19] == started and fields[0] != "Z":
            left.append(f"{pid} {cmd[:80]}")
    return left


def _kill_left(procs: set[tuple[int, str]]) -> None:
    """SIGKILL those of ``procs`` still running (a test that failed must not leave them to the next)."""
    for line in _still_running(procs):
        with contextlib.suppress(ProcessLookupError):
            os.kill(int(line.split()[0]), signal.SIGKILL)


def _wait_gone(procs: set[tuple[int, str]], timeout: float) -> list[str]:
    deadline = time.monotonic() + timeout
    while (left := _still_running(procs)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_sweep_and_leaves_no_ray_process(tmp_path, sig, code):
    """A trial that trains long on a local Ray; once it runs, the signal: the trials are stopped, Ray shut down
    with every process of it (raylet, GCS, agents, workers) gone, one line on stderr with the command that
    resumes, exit 128 + the signal. Every wait is bounded."""
    from usvnav.cli import build_parser

    out = tmp_path / "sw"
    temp = tempfile.mkdtemp(prefix="rt", dir="/tmp")
    argv = ["sweep", "--out", str(out), "--scenarios", "fig10a", "--seeds", "0", "--episodes", "100000", "--set",
            "solved_evals=0", "--quiet"]  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-m", "usvnav.cli", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_ray_env(temp))  # fmt: skip
    said: list[str] = []
    reader = threading.Thread(target=lambda: said.extend(proc.stdout), daemon=True)  # type: ignore[arg-type]
    reader.start()
    trial = out / "trials" / "fig10a" / "solved_evals=0" / "seed0"
    seen: set[tuple[int, str]] = set()
    try:
        deadline = time.monotonic() + 180
        while proc.poll() is None and time.monotonic() < deadline:
            seen |= _descendants(proc.pid)
            if any("submitted" in ln for ln in said) and trial_pid(trial) is not None:
                break  # the trial's worker has started it
            time.sleep(0.1)
        assert proc.poll() is None and trial_pid(trial) is not None, f"the trial never ran: {said}"
        time.sleep(1.0)
        seen |= _descendants(proc.pid)
        assert any(pid == trial_pid(trial) for pid, _ in seen)  # the worker is among the processes watched
        proc.send_signal(sig)
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            seen |= _descendants(proc.pid)
            time.sleep(0.1)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)
        _kill_left(seen)
        subprocess.run(["rm", "-rf", temp], check=False)
    assert proc.returncode == code, stderr
    lines = stderr.strip().splitlines()
    name = signal.Signals(sig).name
    assert "Traceback" not in stderr and lines[-1].startswith(f"usvnav: {name}: sweep stopped, 0 of 1 trials"), stderr
    resume = lines[-1].split("resume with: ", 1)[1]
    assert shlex.split(resume) == ["usvnav", *argv]  # the same sweep again: what finished is kept
    assert build_parser("sweep").parse_args(shlex.split(resume)[1:]) == build_parser("sweep").parse_args(argv)
    assert len(seen) >= 4 and not _wait_gone(seen, 2.0), _still_running(seen)
    assert not (out / "summary.md").exists() and (out / "sweep.json").is_file()


def test_a_driver_killed_with_sigkill_leaves_no_process_it_started(tmp_path):
    """SIGKILL cannot be handled: the sweep's watchdog kills what the driver started. Here a stand-in for Ray's
    agents: a grandchild that ignores SIGTERM and outlives its parent (reparented, as the agents are when the raylet
    dies with the driver)."""
    stand_in = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(600)"
    parent = (f"import subprocess, sys, time; p = subprocess.Popen([sys.executable, '-c', {stand_in!r}]); "
              "print(p.pid, flush=True); time.sleep(2)")  # fmt: skip
    script = tmp_path / "driver.py"
    script.write_text(
        "import subprocess, sys, time\n"
        "from usvnav.experiments.sweep import _Reaper\n"
        "with _Reaper(True):\n"
        f"    subprocess.run([sys.executable, '-c', {parent!r}])\n"
        "    print('ready', flush=True)\n"
        "    time.sleep(600)\n"
    )
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    seen: set[tuple[int, str]] = set()
    try:
        assert proc.stdout is not None
        pid = int(proc.stdout.readline())
        seen = {(pid, Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])}
        assert proc.stdout.readline().strip() == "ready"
        assert _still_running(seen) and pid not in {p for p, _ in _descendants(proc.pid)}  # reparented
        proc.kill()
        proc.wait(timeout=30)
        assert not _wait_gone(seen, 5.0), _still_running(seen)
    finally:
        if proc.poll() is None:
            proc.kill()
        _kill_left(seen)


def test_a_running_trial_is_one_line_read_off_its_metrics(tmp_path):
    from usvnav.experiments.sweep import Trial, running_line

    t = Trial("fig10c", (("lr", 0.001),), 4)
    assert running_line(t, tmp_path) is None  # nothing written yet
    rows = [f"{i},5,1.0,{int(i > 150)},0,0.01" for i in range(1, 201)]  # the last 100: 50 arrived
    (tmp_path / "metrics.csv").write_text("episode,steps,return,success,collision,wall_s\n" + "\n".join(rows) + "\n")
    assert running_line(t, tmp_path) == "  fig10c lr=0.001 seed 4: 200 episodes, success 50%"
    # read while the trial appends: a row cut short is not counted (it used to raise and stop the sweep)
    with (tmp_path / "metrics.csv").open("a") as f:
        f.write("201,5")
    assert running_line(t, tmp_path) == "  fig10c lr=0.001 seed 4: 200 episodes, success 50%"


def _error_line(r: subprocess.CompletedProcess[str]) -> str:
    """The one line of a sweep that failed: exit 2, no traceback, nothing of Ray's (its colours, its
    ``ray::run_trial()`` headline)."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr and "\x1b" not in r.stderr and "ray::" not in r.stderr, r.stderr
    assert lines[0].startswith("usvnav: error: sweep trial "), lines
    return lines[0]


def test_a_trial_that_fails_is_one_line_naming_it_then_the_sweep_resumes(tmp_path, two_node_cluster):
    """A map file the sweep's checks cannot see is missing (only the trial loads its map): the MapError inside the
    Ray task is one line naming the trial, its run directory and the cause's own line, with the command that
    resumes; once the map is there, that command finishes the sweep."""
    from usvnav.maps import load_map, save_npy

    sea = tmp_path / "sea.npy"
    out = tmp_path / "sw"
    argv = ["sweep", "--out", str(out), "--scenarios", "fig10a", "--seeds", "0", "--set", f"map={sea}", "--address",
            two_node_cluster, "--quiet"]  # fmt: skip
    line = _error_line(cli(*argv, timeout=300))
    run = out / "trials" / "fig10a" / f"map={sea}".replace("/", "_") / "seed0"
    assert line.startswith(f"usvnav: error: sweep trial fig10a map={sea} seed 0 failed (run directory {run}): "
                           f"map file not found: {sea}; 0 of 1 trials finished"), line  # fmt: skip
    resume = shlex.split(line.split("resume with: ", 1)[1])
    assert resume[:2] == ["usvnav", "sweep"] and "--address" in resume
    assert not (out / "summary.md").exists()
    save_npy(load_map("simple"), sea)  # the cause fixed
    r = cli(*resume[1:], timeout=300)
    assert r.returncode == 0, r.stderr
    (row,) = read_rows(out)
    assert (row["scenario"], row["settings"], row["solved"]) == ("fig10a", f"map={sea}", "True")


def test_a_trial_whose_worker_dies_with_no_retry_left_is_one_line(tmp_path, two_node_cluster):
    """--retries 0 and the trial's worker killed: Ray gives up on it (WorkerCrashedError, no RayTaskError): one
    line naming the trial and that its retries are used up."""
    out = tmp_path / "sw"
    argv = [sys.executable, "-m", "usvnav.cli", "sweep", "--out", str(out), "--scenarios", "fig10a", "--seeds", "0",
            "--episodes", "100000", "--set", "solved_evals=0", "--retries", "0", "--address", two_node_cluster,
            "--quiet"]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    run = out / "trials" / "fig10a" / "solved_evals=0" / "seed0"
    try:
        deadline = time.monotonic() + 120
        while trial_pid(run) is None and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        assert trial_pid(run) is not None, proc.communicate(timeout=60)
        time.sleep(1.0)
        os.kill(trial_pid(run), signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)
    line = _error_line(subprocess.CompletedProcess(argv, proc.returncode, stdout, stderr))
    assert f"sweep trial fig10a solved_evals=0 seed 0 failed (run directory {run}): its worker died" in line, line
    assert "(--retries 0) are used up" in line and "resume with: usvnav sweep " in line, line


def test_the_cause_of_a_failed_trial_is_its_own_first_line(two_node_cluster):
    """What a trial raised, read off the RayTaskError of a real Ray task: a user error (ValueError, WriteError)
    is its message, anything else (TrainingDiverged, a RuntimeError) its type and message; one line, no colour."""
    from usvnav.experiments.sweep import Trial, TrialFailed, failure_cause

    def diverge(kind: str) -> None:  # nested: pickled by value to the worker
        from usvnav.io import WriteError
        from usvnav.training.loop import TrainingDiverged

        errors = {"diverged": TrainingDiverged("training diverged at episode 812\n(the last checkpoint is kept)"),
                  "write": WriteError("cannot write x.png: no space left on the device"),
                  "value": ValueError("\x1b[31mmap file not found: m.png\x1b[0m")}  # fmt: skip
        raise errors[kind]

    ray.init(address=two_node_cluster, log_to_driver=False, configure_logging=False)
    try:
        task = ray.remote(max_retries=0, num_cpus=1)(diverge)
        causes = {}
        for kind in ("diverged", "write", "value"):
            with pytest.raises(ray.exceptions.RayTaskError) as raised:
                ray.get(task.remote(kind))
            assert "\x1b" in str(raised.value) or "ray::" in str(raised.value)  # what the CLI used to print
            causes[kind] = failure_cause(raised.value, 3)
    finally:
        ray.shutdown()
    assert causes == {
        "diverged": "TrainingDiverged: training diverged at episode 812",
        "write": "cannot write x.png: no space left on the device",
        "value": "map file not found: m.png",
    }
    t = Trial("fig10c", (("lr", 0.001),), 4)
    err = TrialFailed(t, Path("SW/trials") / t.path, causes["diverged"], 2, 5, "usvnav sweep --out SW")
    assert str(err) == (
        "sweep trial fig10c lr=0.001 seed 4 failed (run directory SW/trials/fig10c/lr=0.001/seed4): TrainingDiverged: "
        "training diverged at episode 812; 2 of 5 trials finished, the others resume from their last checkpoints; "
        "once the cause is fixed, resume with: usvnav sweep --out SW"
    )


def test_the_resume_command_of_a_sweep_is_the_same_sweep():
    """The flags :func:`resume_command` writes parse back (as ``usvnav sweep`` parses them) to the same sweep, so
    to the same ``sweep.json``."""
    from usvnav.cli import build_parser
    from usvnav.cli.experiments import SWEEP_KEYS
    from usvnav.experiments.sweep import merge_settings, resume_command

    grid = (("lr", (0.0005, 1e-3)), ("random_start", (True, False)), ("mode", ("fixed",)), ("speed", (30.0, 50)))
    every = {"episodes": 500, "cpus_per_trial": 2, "retries": 0, "checkpoint_every_s": 0.3}
    configs = [SweepConfig(("fig10a",), (0,)), SweepConfig(("fig10a", "fig10c"), (0, 1, 2, 7, 9, 10), grid, **every)]
    for config in configs:
        words = shlex.split(resume_command(config, Path("/tmp/s w"), "127.0.0.1:6379"))
        assert words[:2] == ["usvnav", "sweep"]
        args = build_parser("sweep").parse_args(words[1:])
        assert args.out == Path("/tmp/s w") and args.address == "127.0.0.1:6379"
        spec = {key: vars(args)[key] for key in SWEEP_KEYS if vars(args)[key] is not None}
        if args.set:
            spec["set"] = merge_settings({}, args.set)
        assert SweepConfig.from_mapping(spec) == config


def test_a_kept_trial_of_other_settings_is_refused_before_ray_starts(tmp_path, capsys):
    """A trial's run directory with a checkpoint trained on other settings than the sweep asks for (edited, or an
    older usvnav's defaults) used to resume silently on the old ones: one line naming the trial and the settings
    that differ, exit 2, Ray never started, the run left as it was. A finished one alike."""
    from usvnav.experiments.runner import RunConfigDiffers, train_or_resume
    from usvnav.experiments.sweep import Trial, claim

    out = tmp_path / "sw"
    config = SweepConfig(("fig10a",), (0,), episodes=30)
    claim(out, config)
    (trial,) = config.trials()
    run = out / "trials" / trial.path
    other = Trial("fig10a", (("lr", 0.0123),), 0, 30).config()
    train(other, run, progress=False)  # a checkpoint, not yet evaluated: the sweep would resume it
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    asked = trial.config().dqn.lr
    argv = ["sweep", "--out", str(out), "--scenarios", "fig10a", "--seeds", "0", "--episodes", "30", "--quiet"]
    for finished in (False, True):
        if finished:
            (run / "eval.json").write_text("{}")
            before["eval.json"] = b"{}"
        rc, lines = run_main(argv, capsys)
        assert rc == 2 and len(lines) == 1, lines
        assert lines[0].startswith(f"usvnav: error: sweep trial fig10a default seed 0: its run directory {run} "
                                   "holds a run of other settings than the sweep asks for (dqn.lr 0.0123 -> "
                                   f"{asked}; the run's value first)"), lines[0]  # fmt: skip
        assert not ray.is_initialized()
        assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before
    (run / "eval.json").unlink()
    with pytest.raises(RunConfigDiffers, match=r"^scenario fig10a: .*\(dqn\.lr 0\.0123 -> ") as raised:
        train_or_resume(trial.config(), run, what="scenario fig10a", asker="the report")
    assert raised.value.changes == [f"dqn.lr 0.0123 -> {asked}"]
