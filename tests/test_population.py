"""``--population K``: independent learners for one mission, the member a run keeps, resume and failures."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cli_helpers import one_line, run_cli
from usvnav.training.config import resolve_config, usvnav_defaults
from usvnav.training.members import member_config, member_seed
from usvnav.training.population import Ranked

# DQN members on a short budget: the mechanism is the learner's, and the numpy DQN starts in a moment.
TRAIN = [
    "train",
    "single",
    "--scenario",
    "fig10d",
    "--quiet",
    "--episodes",
    "800",
    "--solved-evals",
    "0",
    "--population",
    "2",
]


def test_member_seeds_are_the_runs_own_for_member_0_and_never_shared_between_runs():
    assert member_seed(5, 0) == 5
    seeds = [member_seed(s, k) for s in range(3) for k in range(4)]
    assert len(set(seeds)) == len(seeds)
    assert member_seed(1, 2) == member_seed(1, 2)  # drawn, not random
    cfg = resolve_config("single", settings={"population": 3, "seed": 7})
    m = member_config(cfg, 1)
    assert (m.population, m.seed) == (1, member_seed(7, 1))
    assert member_config(cfg, 0) == resolve_config("single", settings={"seed": 7})  # member 0 = the plain run


def test_the_ranking_prefers_solving_then_arriving_then_fewer_steps_then_return_then_the_lower_member():
    r = [
        Ranked(0, 0, False, False, 5, 9.0),  # collides early with a good return: last
        Ranked(1, 1, False, True, 20, -3.0),  # arrives out of shape
        Ranked(2, 2, True, True, 25, -1.0),  # solves, long
        Ranked(3, 3, True, True, 21, -4.0),  # solves, shorter, worse return
        Ranked(4, 4, True, True, 21, -2.0),  # solves, as short, better return
        Ranked(5, 5, True, True, 21, -2.0),  # the same: the lower member first
    ]
    order = [x.member for x in sorted(r, key=Ranked.key, reverse=True)]
    assert order == [4, 5, 3, 2, 1, 0]


def test_population_defaults_and_refusals():
    assert usvnav_defaults("single", 50.0, algo="sac").population == 8
    assert usvnav_defaults("formation", 30.0, algo="sac").population == 8
    assert usvnav_defaults("single", 50.0).population == 1
    with pytest.raises(ValueError, match="population"):
        resolve_config("single", settings={"population": 0})
    with pytest.raises(ValueError, match="mission set"):
        resolve_config("generalist", settings={"population": 2})


def _policy(run: Path) -> bytes:
    return (run / "policy.safetensors").read_bytes()


@pytest.fixture(scope="module")
def population_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("pop") / "run"
    r = run_cli(*TRAIN, "--seed", "3", "--out", str(run))
    assert r.returncode == 0, r.stderr
    return run


@pytest.mark.slow
def test_a_population_keeps_its_best_ranked_member_whose_member_0_is_the_plain_run(population_run, tmp_path):
    run = population_run
    summary = json.loads((run / "summary.json").read_text())
    members = [Ranked(**{k: m[k] for k in Ranked._fields}) for m in summary["members"]]
    assert [m.member for m in members] == [0, 1]
    assert summary["member"] == max(members, key=Ranked.key).member
    kept = run / "members" / str(summary["member"])
    for name in ("policy.safetensors", "policy.json", "metrics.csv"):
        assert (run / name).read_bytes() == (kept / name).read_bytes()
    assert summary["env_steps"] == sum(
        json.loads((run / "members" / str(k) / "summary.json").read_text())["env_steps"] for k in range(2)
    )
    # member 0 is bit for bit the run that --population 1 trains from the same seed
    plain = tmp_path / "plain"
    r = run_cli(*TRAIN[:-2], "--seed", "3", "--out", str(plain))
    assert r.returncode == 0, r.stderr
    assert _policy(run / "members" / "0") == _policy(plain)
    # and the run directory reads as any run: eval of the kept member's policy
    r = run_cli("eval", str(run))
    kept_rank = members[summary["member"]]
    assert r.returncode == (0 if kept_rank.solves else 1), r.stderr  # eval's status: 1 = the rollout fails
    assert json.loads((run / "eval.json").read_text())["steps"] == kept_rank.steps
    assert (run / "members.png").stat().st_size > 10_000  # every member's route, the kept one named


@pytest.mark.slow
def test_sigterm_stops_every_member_after_its_checkpoint_and_resume_matches_an_uninterrupted_run(tmp_path):
    # members long enough (about 2 s each here) for the signal to land while they train: at TRAIN's 800 episodes a
    # member takes 0.05-0.08 s on the current build machine, and the signal came after the run had finished
    longer = [*TRAIN[:6], "8000", *TRAIN[7:]]
    reference = tmp_path / "reference"
    r = run_cli(*longer, "--seed", "3", "--out", str(reference))
    assert r.returncode == 0, r.stderr
    run = tmp_path / "run"
    p = subprocess.Popen(
        [sys.executable, "-m", "usvnav.cli", *longer, "--seed", "3", "--out", str(run)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    members = [run / "members" / str(k) / "metrics.csv" for k in range(2)]
    while not all(m.exists() for m in members) and time.time() < deadline and p.poll() is None:
        time.sleep(0.02)
    time.sleep(0.5)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    assert "--resume" in err
    assert not (run / "summary.json").exists()
    r = run_cli("train", "single", "--resume", str(run), "--quiet")
    assert r.returncode == 0, r.stderr
    assert _policy(run) == _policy(reference)
    for k in range(2):
        assert _policy(run / "members" / str(k)) == _policy(reference / "members" / str(k))


@pytest.mark.slow
def test_a_signal_after_the_last_member_finished_interrupts_and_resume_completes(population_run, tmp_path, monkeypatch):
    # SIGTERM while the finished members are ranked: before, the default action killed the process there (exit
    # -15, no message); now the run stops as during training, no summary, and --resume ranks them again.
    import os
    import shutil

    from usvnav.training import population as pop
    from usvnav.training.loop import TrainingInterrupted, train
    from usvnav.training.runs import load_config

    run = tmp_path / "run"
    shutil.copytree(population_run, run)
    for name in ("summary.json", "eval.json", "policy.safetensors"):
        (run / name).unlink()
    ranked = pop.best_member

    def ranked_then_signalled(*args, **kwargs):
        result = ranked(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGTERM)
        return result

    monkeypatch.setattr(pop, "best_member", ranked_then_signalled)
    with pytest.raises(TrainingInterrupted) as stopped:
        train(load_config(run), run, progress=False, resume=True)
    assert stopped.value.signum == signal.SIGTERM and not (run / "summary.json").exists()
    monkeypatch.setattr(pop, "best_member", ranked)
    train(load_config(run), run, progress=False, resume=True)
    assert _policy(run) == _policy(population_run)
    assert (
        json.loads((run / "summary.json").read_text())["member"]
        == json.loads((population_run / "summary.json").read_text())["member"]
    )


@pytest.mark.slow
def test_a_member_that_fails_is_one_line_naming_it_and_the_others_keep_their_files(population_run, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(population_run, run)
    (run / "members" / "1" / "summary.json").unlink()
    (run / "members" / "1" / "checkpoint.safetensors").write_bytes(b"not a checkpoint")
    before = _policy(run / "members" / "0")
    r = run_cli("train", "single", "--resume", str(run), "--quiet")
    line = one_line(r)
    assert "population member 1" in line and "--resume" in line
    assert _policy(run / "members" / "0") == before
