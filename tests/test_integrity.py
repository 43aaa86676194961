"""Nothing silent (issue 41): a policy or a checkpoint whose bytes changed, weights that are not finite, a run's
config.json edited since its last checkpoint, and a failed write that names a checkpoint which does not exist are
each refused in one line (exit 2), never planned or trained on."""

from __future__ import annotations

import errno
import hashlib
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from safetensors import safe_open
from safetensors.numpy import load_file, save

from usvnav.cli import main
from usvnav.training import checkpoint as ckpt
from usvnav.training import runs
from usvnav.training.runs import SHIPPED_GENERALIST, RunError

TRAIN = ["train", "single", "--scenario", "fig10d", "--seed", "3", "--quiet"]
PLAN = ["plan", "rl", "--map", "simple", "--lookahead", "0"]


def error_line(capsys) -> str:
    """The one line of a refusal on stderr (the caller checked exit status 2)."""
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("usvnav: error: "), lines
    return lines[0]


def flip_tensor_bytes(path: Path, n: int = 64, at: int = 1000) -> None:
    """Invert ``n`` bytes of the tensor data (past the header) of a safetensors file."""
    data = bytearray(path.read_bytes())
    start = 8 + int.from_bytes(data[:8], "little") + at
    data[start : start + n] = bytes(b ^ 0xFF for b in data[start : start + n])
    path.write_bytes(bytes(data))


@pytest.fixture
def policy_copy(tmp_path):
    run = tmp_path / "policy"
    shutil.copytree(SHIPPED_GENERALIST, run)
    return run


# ------------------------------------------------------------------------------------------------ policies
def test_the_shipped_policy_json_holds_the_hash_of_the_shipped_weights():
    meta = json.loads((SHIPPED_GENERALIST / "policy.json").read_text())
    assert meta["sha256"] == hashlib.sha256((SHIPPED_GENERALIST / "policy.safetensors").read_bytes()).hexdigest()


def test_a_policy_with_flipped_bytes_is_refused_and_the_intact_copy_plans(policy_copy, capsys):
    assert main([*PLAN, "--policy", str(policy_copy)]) == 0  # the copy as shipped plans
    assert "success" in capsys.readouterr().out
    flip_tensor_bytes(policy_copy / "policy.safetensors")
    assert main([*PLAN, "--policy", str(policy_copy)]) == 2
    line = error_line(capsys)
    assert f"policy {policy_copy / 'policy.safetensors'} is corrupted" in line
    assert "SHA-256 does not match policy.json" in line
    with pytest.raises(RunError, match="is corrupted: its SHA-256 does not match policy.json"):
        runs.load_policy(policy_copy)


def test_non_finite_weights_with_a_matching_hash_are_refused_naming_the_tensor(policy_copy, capsys):
    path = policy_copy / "policy.safetensors"
    with safe_open(str(path), framework="numpy") as f:
        metadata = f.metadata()
    tensors = load_file(str(path))
    blob = save({k: np.full_like(v, np.nan) for k, v in tensors.items()}, metadata=metadata)
    path.write_bytes(blob)
    meta = json.loads((policy_copy / "policy.json").read_text())
    (policy_copy / "policy.json").write_text(json.dumps({**meta, "sha256": hashlib.sha256(blob).hexdigest()}))
    assert main([*PLAN, "--policy", str(policy_copy)]) == 2
    line = error_line(capsys)
    assert "is corrupted: tensor 'advantage.bias' holds 13 NaN or infinite values" in line, line
    tensors["trunk.2.weight"][3, 4] = np.inf  # one infinite weight, and a policy.json of before the hashes
    path.write_bytes(save(tensors, metadata=metadata))
    (policy_copy / "policy.json").write_text(json.dumps(legacy_meta(meta)))
    with pytest.raises(RunError, match="tensor 'trunk.2.weight' holds 1 NaN or infinite values"):
        runs.load_policy(policy_copy)


def legacy_meta(meta: dict) -> dict:
    """A policy.json as usvnav wrote it before the hashes (tests/data/legacy_runs: neither key)."""
    return {k: v for k, v in meta.items() if k not in ("sha256", "config_sha256")}


def test_a_policy_json_of_before_the_hashes_still_loads(policy_copy):
    meta = json.loads((policy_copy / "policy.json").read_text())
    (policy_copy / "policy.json").write_text(json.dumps(legacy_meta(meta)))
    assert runs.load_policy(policy_copy).obs_dim == 32
    for key in ("sha256", "config_sha256"):
        (policy_copy / "policy.json").write_text(json.dumps({**meta, key: "not a hash"}))
        with pytest.raises(RunError, match=f"{key} must be 64 lowercase hex digits"):
            runs.load_policy(policy_copy)


PLAN_EMPTY = ["plan", "rl", "--map", "empty", "--start", "100", "100", "0", "--goal", "300", "300"]


def test_a_policy_without_its_policy_json_is_refused(policy_copy, capsys):
    (policy_copy / "policy.json").unlink()
    flip_tensor_bytes(policy_copy / "policy.safetensors")
    assert main([*PLAN_EMPTY, "--policy", str(policy_copy)]) == 2
    line = error_line(capsys)
    assert f"{policy_copy}: policy.json missing: the policy's integrity cannot be checked; restore it" in line, line
    with pytest.raises(RunError, match="policy.json missing"):  # --init-from reads it alike
        main([*TRAIN, "--episodes", "5", "--out", str(policy_copy.parent / "x"), "--init-from", str(policy_copy)])
        raise RunError(error_line(capsys))


def test_deleting_the_hash_from_policy_json_does_not_make_a_policy_legacy(policy_copy, trained, tmp_path, capsys):
    meta = json.loads((policy_copy / "policy.json").read_text())  # the shipped one: it records config_sha256
    (policy_copy / "policy.json").write_text(json.dumps({k: v for k, v in meta.items() if k != "sha256"}))
    flip_tensor_bytes(policy_copy / "policy.safetensors")
    assert main([*PLAN_EMPTY, "--policy", str(policy_copy)]) == 2
    assert f"{policy_copy / 'policy.json'}: sha256 missing: the policy's integrity cannot be checked" in error_line(
        capsys
    )
    # A policy written now records its config's hash in the safetensors header too (covered by the file's hash):
    # no edit of policy.json makes it legacy, nor hides weights changed since.
    run = tmp_path / "new"
    shutil.copytree(trained, run)
    path = run / "policy.safetensors"
    with safe_open(str(path), framework="numpy") as f:
        header = json.loads(f.metadata()["usvnav"])
    meta = json.loads((run / "policy.json").read_text())
    assert header["config_sha256"] == meta["config_sha256"] and runs.is_sha256(meta["config_sha256"])
    tensors = load_file(str(path))
    path.write_bytes(save({k: 2 * v for k, v in tensors.items()}, metadata={"usvnav": json.dumps(header)}))
    for drop in (("sha256",), ("sha256", "config_sha256")):
        (run / "policy.json").write_text(json.dumps({k: v for k, v in meta.items() if k not in drop}))
        with pytest.raises(RunError, match="sha256 missing: the policy's integrity cannot be checked"):
            runs.load_policy(run)
    path.write_bytes(save(tensors, metadata={"usvnav": json.dumps(header)}))  # the weights as trained
    sealed = hashlib.sha256(path.read_bytes()).hexdigest()
    (run / "policy.json").write_text(json.dumps({**legacy_meta(meta), "sha256": sealed}))
    with pytest.raises(RunError, match="policy.json: config_sha256 missing"):
        runs.load_policy(run)
    (run / "policy.json").write_text(json.dumps({**meta, "sha256": sealed, "config_sha256": "0" * 64}))
    with pytest.raises(RunError, match="its config_sha256 does not match the policy's"):
        runs.load_policy(run)
    (run / "policy.json").write_text(json.dumps({**meta, "sha256": sealed}))
    assert runs.load_policy(run).obs_dim == 3


# ------------------------------------------------------------------------------------------------ weight magnitude
def test_weights_of_a_magnitude_no_network_trains_to_are_refused(policy_copy, capsys):
    path = policy_copy / "policy.safetensors"
    with safe_open(str(path), framework="numpy") as f:
        metadata = f.metadata()
    tensors = load_file(str(path))
    tensors["trunk.0.weight"][0, :5] = 1e30  # finite: the finiteness check passes it
    blob = save(tensors, metadata=metadata)
    path.write_bytes(blob)
    meta = json.loads((policy_copy / "policy.json").read_text())
    (policy_copy / "policy.json").write_text(json.dumps({**meta, "sha256": hashlib.sha256(blob).hexdigest()}))
    message = "is corrupted: tensor 'trunk.0.weight' holds values of magnitude 1e+30, beyond any trained network's"
    with pytest.raises(RunError, match=re.escape(message)):
        runs.load_policy(policy_copy)
    (policy_copy / "policy.json").write_text(json.dumps(legacy_meta(meta)))  # no hash: no 60 s of overflows either
    assert main([*PLAN_EMPTY, "--policy", str(policy_copy)]) == 2
    assert message in error_line(capsys)


def test_the_weight_bound_is_far_above_every_trained_policy(trained, capsys):
    tops = {}
    for name, run in (("shipped generalist", SHIPPED_GENERALIST), ("fig10d run", trained)):
        tensors = load_file(str(run / "policy.safetensors"))
        tops[name] = max(float(np.max(np.abs(v))) for v in tensors.values())
        assert runs.load_policy(run) is not None
    with capsys.disabled():
        print(f"\nmax |w|: {tops} (bound {runs.MAX_WEIGHT:g})")
    assert all(top < runs.MAX_WEIGHT / 1e4 for top in tops.values()), tops


# ------------------------------------------------------------------------------------------------ policy configs
def test_the_shipped_policy_json_records_the_hash_of_its_config():
    meta = json.loads((SHIPPED_GENERALIST / "policy.json").read_text())
    cfg = json.loads((SHIPPED_GENERALIST / "config.json").read_text())
    cfg.pop("episodes")  # a network does not depend on the episode budget (the checkpoint's record omits it too)
    canonical = json.dumps(cfg, sort_keys=True, separators=(",", ":"))
    assert meta["config_sha256"] == hashlib.sha256(canonical.encode()).hexdigest() == runs.config_sha256(cfg)


def test_a_policy_whose_config_json_was_edited_is_refused(policy_copy, capsys):
    edit_config(policy_copy, lambda c: c["env"].update(sensor_range=60.0))
    assert main([*PLAN_EMPTY, "--policy", str(policy_copy)]) == 2
    line = error_line(capsys)
    assert f"{policy_copy / 'config.json'} changed since the policy {policy_copy / 'policy.safetensors'} was " in line
    assert "does not match policy.json's config_sha256" in line and "restore config.json" in line, line
    edit_config(policy_copy, lambda c: c["env"].update(sensor_range=120.0))  # restored (re-indented): plans
    edit_config(policy_copy, lambda c: c.update(episodes=1))  # the episode budget is not the policy's
    assert runs.load_policy(policy_copy).obs_dim == 32


def test_an_edited_config_of_a_trained_run_is_refused_naming_the_change(run, capsys):
    edit_config(run, lambda c: c["env"].update(speed=30.0))
    with pytest.raises(RunError, match=r"config.json changed since the policy .* was trained with it: env.speed 50.0"):
        runs.load_policy(run)
    assert main(["eval", str(run), "--json", str(run / "e.json"), "--plot", str(run / "e.png")]) == 2
    assert "changed since the policy" in error_line(capsys)
    edit_config(run, lambda c: c["env"].update(speed=50.0))
    assert runs.load_policy(run).obs_dim == 3


# ------------------------------------------------------------------------------------------------ training runs
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny run (30 episodes of Fig. 10d, about a second) with its checkpoint."""
    run = tmp_path_factory.mktemp("integrity") / "run"
    assert main([*TRAIN, "--episodes", "30", "--out", str(run)]) == 0
    return run


@pytest.fixture
def run(trained, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(trained, copy)
    return copy


def resume(run: Path, *extra: str) -> int:
    return main(["train", "single", "--resume", str(run), "--quiet", "--episodes", "40", *extra])


def test_a_run_writes_its_hashes_and_resumes(run):
    meta = json.loads((run / "policy.json").read_text())
    assert meta["sha256"] == hashlib.sha256((run / "policy.safetensors").read_bytes()).hexdigest()
    _, cmeta = ckpt.read_checkpoint(run)
    assert runs.is_sha256(cmeta["sha256"]) and cmeta["config"]["seed"] == 3 and "episodes" not in cmeta["config"]
    assert cmeta["config_sha256"] == ckpt.config_sha256(ckpt.config_record(runs.load_config(run)))
    assert meta["config_sha256"] == cmeta["config_sha256"]
    assert resume(run) == 0  # a larger budget: the policy still matches its config
    assert json.loads((run / "policy.json").read_text())["episodes"] == 40 and runs.load_policy(run).obs_dim == 3


def test_a_checkpoint_with_flipped_bytes_is_refused(run, capsys):
    before = (run / "metrics.csv").read_bytes()
    flip_tensor_bytes(run / "checkpoint.safetensors", at=200)
    assert resume(run) == 2
    line = error_line(capsys)
    assert f"checkpoint {run / 'checkpoint.safetensors'} is corrupted: its SHA-256 does not match" in line, line
    assert (run / "metrics.csv").read_bytes() == before  # nothing truncated or written


def test_a_checkpoint_with_huge_or_non_finite_weights_is_refused(run, capsys):
    path = run / "checkpoint.safetensors"
    tensors, meta = ckpt.read_checkpoint(run)
    huge = {k: np.full_like(v, 1e30) if k.startswith("online.") else v for k, v in tensors.items()}
    path.write_bytes(save(huge, metadata={"usvnav": json.dumps(meta)}))  # weights edited, the recorded hash stale
    assert resume(run) == 2
    assert "is corrupted: its SHA-256 does not match" in error_line(capsys)
    nan = {k: np.full_like(v, np.nan) if k == "target.2.weight" else v for k, v in tensors.items()}
    ckpt._write(run, nan, meta)  # sealed with its own new hash: only the finiteness check sees it
    ckpt._verify(path, json.loads(load_meta(path)))
    assert resume(run) == 2
    assert "is corrupted: tensor 'target.2.weight' holds 104 NaN or infinite values" in error_line(capsys)


def load_meta(path: Path) -> str:
    with safe_open(str(path), framework="numpy") as f:
        return f.metadata()["usvnav"]


def edit_config(run: Path, edit) -> None:
    cfg = json.loads((run / "config.json").read_text())
    edit(cfg)
    (run / "config.json").write_text(json.dumps(cfg, indent=2))


@pytest.mark.parametrize(
    "edit, named",
    [
        (lambda c: c.pop("env"), "config.json: the env section is missing"),
        (lambda c: c.pop("dqn"), "config.json: the dqn section is missing"),
        (lambda c: c.update(seed=4), "config.json of run {run} changed since its last checkpoint"),
        (lambda c: c.update(map="simple"), 'map "complex" -> "simple"'),
        (lambda c: c["env"].update(speed=30.0), "env.speed 50.0 -> 30.0"),
        (lambda c: c.pop("seed"), "seed 3 -> 0"),  # a key deleted: the default that would stand in is named
    ],
)
def test_resume_refuses_an_edited_config_naming_the_change(run, capsys, edit, named):
    before = (run / "metrics.csv").read_bytes()
    edit_config(run, edit)
    assert resume(run) == 2
    line = error_line(capsys)
    assert named.format(run=run) in line, line
    assert (run / "metrics.csv").read_bytes() == before


def test_the_refusal_names_every_change_and_says_how_to_accept(run, capsys):
    edit_config(run, lambda c: c.update(seed=4, epsilon=0.2))
    assert resume(run) == 2
    line = error_line(capsys)
    assert line == (
        f"usvnav: error: config.json of run {run} changed since its last checkpoint and does not match it: "
        "epsilon 0.1 -> 0.2, seed 3 -> 4; resume with --accept-config-change to train on the edited settings"
    )
    with pytest.raises(ckpt.ConfigChanged) as info:  # the Python API refuses alike
        from usvnav.api import train

        train("single", run, resume=True)
    assert info.value.changes == ["epsilon 0.1 -> 0.2", "seed 3 -> 4"]


def test_accept_config_change_resumes_on_the_edited_config_and_records_it(run, capsys):
    edit_config(run, lambda c: c.update(seed=4))
    assert resume(run, "--accept-config-change") == 0
    assert "on its edited config: seed 3 -> 4" in capsys.readouterr().err
    _, meta = ckpt.read_checkpoint(run)
    assert meta["config"]["seed"] == 4 and meta["state"]["episodes"] == 40
    assert main(["train", "single", "--resume", str(run), "--quiet", "--episodes", "45"]) == 0  # recorded: no refusal
    assert main([*TRAIN, "--episodes", "5", "--out", str(run.parent / "new"), "--accept-config-change"]) == 2
    assert "--accept-config-change goes with --resume" in error_line(capsys)


@pytest.fixture
def holder():
    """Another process holding a run's writer lock: ``holder(run)``; killed after the test."""
    procs = []

    def hold(run: Path) -> None:
        code = (
            "import time; from pathlib import Path\nfrom usvnav.training.runs import writer_lock\n"
            f"with writer_lock(Path({str(run)!r}), new=False):\n    print('held', flush=True); time.sleep(60)"
        )
        p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
        procs.append(p)
        assert p.stdout.readline().strip() == "held"

    yield hold
    for p in procs:
        p.kill()
        p.wait()


def test_accept_config_change_on_a_run_another_process_writes_changes_nothing(run, capsys, holder):
    edit_config(run, lambda c: c.update(seed=4))
    before = {name: (run / name).read_bytes() for name in ("checkpoint.safetensors", "metrics.csv", "policy.json")}
    holder(run)
    assert resume(run, "--accept-config-change") == 2
    assert f"run directory {run} is being written by another usvnav process" in error_line(capsys)
    assert {name: (run / name).read_bytes() for name in before} == before
    with pytest.raises(RunError, match="being written by another usvnav process"):  # the API's rewrite is locked
        ckpt.accept_config_change(run, runs.load_config(run))
    assert (run / "checkpoint.safetensors").read_bytes() == before["checkpoint.safetensors"]


def test_accept_config_change_of_a_resume_that_fails_changes_nothing(run, capsys):
    edit_config(run, lambda c: c.update(seed=4))
    checkpoint = (run / "checkpoint.safetensors").read_bytes()
    assert main(["train", "formation", "--resume", str(run), "--quiet", "--accept-config-change"]) == 2
    assert "is a single run, not formation" in error_line(capsys)
    assert (run / "checkpoint.safetensors").read_bytes() == checkpoint
    edit_config(run, lambda c: c["dqn"].update(hidden=[7, 7]))  # a network the checkpoint's weights do not fit
    assert resume(run, "--accept-config-change") == 2
    assert "does not match the run's config" in error_line(capsys)
    assert (run / "checkpoint.safetensors").read_bytes() == checkpoint
    assert resume(run) == 2  # still the recorded config: the refusal names both changes
    assert "dqn.hidden [8, 13] -> [7, 7], seed 3 -> 4" in error_line(capsys)


def test_a_config_whose_section_is_missing_is_refused_when_evaluated_too(run):
    edit_config(run, lambda c: c.pop("env"))
    with pytest.raises(RunError, match="the env section is missing"):
        runs.load_config(run)


# ------------------------------------------------------------------------------------------------ failed writes
def test_a_new_run_that_cannot_be_written_does_not_claim_a_checkpoint(tmp_path, capsys, monkeypatch):
    import contextlib

    @contextlib.contextmanager
    def read_only(run, new):
        raise OSError(errno.EROFS, "Read-only file system", str(run))
        yield  # pragma: no cover

    monkeypatch.setattr(runs, "writer_lock", read_only)
    out = tmp_path / "ro" / "run"
    assert main([*TRAIN, "--episodes", "5", "--out", str(out)]) == 2
    line = error_line(capsys)
    assert "Read-only file system" in line and "no checkpoint was written, so there is nothing to resume" in line
    assert "intact" not in line and "--resume" not in line


def test_a_failed_checkpoint_write_of_a_run_with_one_says_it_is_intact(run, capsys, monkeypatch):
    from usvnav.io import write_error

    real = ckpt.atomic_write_bytes

    def full(path, data):
        if path.name != ckpt.FILENAME:
            return real(path, data)
        raise write_error(path, OSError(errno.ENOSPC, "No space left on device"))

    monkeypatch.setattr(ckpt, "atomic_write_bytes", full)
    assert resume(run) == 2
    line = error_line(capsys)
    assert f"cannot write {run / 'checkpoint.safetensors'}: no space left on the device" in line
    assert f"intact (continue with: usvnav train single --resume {run})" in line
