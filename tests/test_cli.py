"""Short end-to-end runs of the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from safetensors.numpy import load_file

from usvnav.cli import main
from usvnav.training.runs import load_agent, load_config


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "usvnav.cli", *args], capture_output=True, text=True, timeout=300)


def test_maps_list_and_show(tmp_path, capsys):
    assert main(["maps", "list"]) == 0
    out = capsys.readouterr().out
    for name in ("simple", "intermediate", "complex", "dense"):
        assert name in out
    assert (
        main(
            [
                "maps",
                "show",
                "complex",
                "--png",
                str(tmp_path / "c.png"),
                "--npy",
                str(tmp_path / "c.npy"),
                "--figure",
                str(tmp_path / "f.png"),
            ]
        )
        == 0
    )
    occ = np.load(tmp_path / "c.npy")
    from usvnav.maps import load_png, named_map

    np.testing.assert_array_equal(occ, named_map("complex").occ)
    np.testing.assert_array_equal(load_png(tmp_path / "c.png").occ, occ)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["train", "single", "--speed", "-4", "--out", "X"], "--speed"),
        (["train", "single", "--episodes", "0", "--out", "X"], "--episodes"),
        (["train", "single", "--map", "missing.png", "--out", "X"], "not found"),
        (["train", "single", "--map", "atlantis", "--out", "X"], "unknown map"),
        (["train", "single", "--preset", "bogus", "--out", "X"], "--preset"),
        (["eval", "no-such-run"], "not found"),
        (["maps", "show", "missing.npy"], "not found"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(tmp_path, argv, needle):
    argv = [str(tmp_path / a) if a == "X" else a for a in argv]
    r = run_cli(*argv)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_start_on_land_in_user_map_is_exit_2(tmp_path):
    from usvnav.maps import save_png
    from usvnav.maps.grid import OccupancyGrid

    occ = np.zeros((100, 100), bool)
    occ[80:, :20] = True  # land where the scaled paper start would be
    save_png(OccupancyGrid(occ), tmp_path / "m.png")
    (tmp_path / "m.json").write_text(json.dumps({"scenario": {"start": [10, 90, 0], "goal": [90, 10]}}))
    r = run_cli("train", "single", "--map", str(tmp_path / "m.png"), "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and "start (10, 90) is on land" in r.stderr


@pytest.mark.slow
def test_train_eval_plot_round_trip(tmp_path):
    run = tmp_path / "run"
    r = run_cli(
        "train", "single", "--scenario", "fig10d", "--episodes", "400", "--seed", "1", "--out", str(run), "--quiet"
    )
    assert r.returncode == 0, r.stderr
    for f in (
        "config.json",
        "metrics.csv",
        "policy.safetensors",
        "policy.json",
        "eval.json",
        "trajectory.png",
        "training_curve.png",
    ):
        assert (run / f).is_file(), f
    lines = (run / "metrics.csv").read_text().splitlines()
    assert lines[0] == "episode,steps,return,success,collision,wall_s"
    assert len(lines) == 401
    cfg = load_config(run)
    assert cfg.map == "complex" and cfg.env.speed == 50.0 and cfg.episodes == 400
    meta = json.loads((run / "policy.json").read_text())
    assert meta["network"] == [3, 8, 13, 13] and meta["episodes"] == 400
    tensors = load_file(str(run / "policy.safetensors"))
    assert tensors["0.weight"].shape == (8, 3)

    # eval JSON shape (SPEC 7), start state first; re-running eval reproduces it exactly.
    ev = json.loads((run / "eval.json").read_text())
    assert set(ev) >= {"map", "goal", "goal_half", "success", "collision", "steps", "vessels", "metrics"}
    path = ev["vessels"][0]["path"]
    assert path[0][:2] == [40.0, 460.0] and len(path) == ev["steps"] + 1
    r2 = run_cli("eval", str(run), "--json", str(tmp_path / "e.json"), "--plot", str(tmp_path / "e.png"))
    assert r2.returncode in (0, 1), r2.stderr
    assert json.loads((tmp_path / "e.json").read_text()) == ev
    r3 = run_cli("plot", str(run))
    assert r3.returncode in (0, 1), r3.stderr

    # save/load reproduces the actions exactly
    agent = load_agent(run, cfg)
    obs = np.random.default_rng(0).random((256, 3), dtype=np.float32)
    from usvnav.learners.dqn import MLP

    twin = MLP(agent.online.sizes)
    twin.load_state_dict(tensors)
    np.testing.assert_array_equal(agent.greedy(obs), twin.forward(obs).argmax(1))

    # the same seed gives the same metrics (wall-clock column aside) and the same weights
    run_b = tmp_path / "run_b"
    r4 = run_cli(
        "train", "single", "--scenario", "fig10d", "--episodes", "400", "--seed", "1", "--out", str(run_b), "--quiet"
    )
    assert r4.returncode == 0

    def strip_wall(p):
        return [ln.rsplit(",", 1)[0] for ln in p.read_text().splitlines()]

    assert strip_wall(run / "metrics.csv") == strip_wall(run_b / "metrics.csv")
    tb = load_file(str(run_b / "policy.safetensors"))
    for k in tensors:
        np.testing.assert_array_equal(tensors[k], tb[k])

    # an existing run directory is never overwritten
    r5 = run_cli("train", "single", "--episodes", "5", "--out", str(run))
    assert r5.returncode == 2 and "already holds a run" in r5.stderr
    assert len((run / "metrics.csv").read_text().splitlines()) == 401


@pytest.mark.slow
def test_formation_train_eval_outputs(tmp_path):
    run = tmp_path / "f"
    r = run_cli("train", "formation", "--scenario", "fig14a", "--episodes", "300", "--out", str(run), "--quiet")
    assert r.returncode == 0, r.stderr
    ev = json.loads((run / "eval.json").read_text())
    assert ev["kind"] == "formation" and ev["mode"] == "flexible"
    assert [v["name"] for v in ev["vessels"]] == ["leader", "follower_1", "follower_2"]
    m = ev["metrics"]
    for key in (
        "fraction_steps_all_pairs_in_range",
        "min_inter_vessel_distance_px",
        "pair_mean_range_error_px",
        "joint_actions",
        "path_length_px",
        "min_clearance_px",
    ):
        assert key in m
    assert len(m["joint_actions"]) == ev["steps"]
    lines = (run / "actions.csv").read_text().splitlines()
    assert lines[0] == "step,joint_action,paper_index,leader_deg,follower_1_deg,follower_2_deg"
    assert len(lines) == ev["steps"] + 1
    for f in ("trajectory.png", "pair_distances.png", "training_curve.png"):
        assert (run / f).is_file()
    meta = json.loads((run / "policy.json").read_text())
    assert meta["network"] == [21, 20, 27, 27]  # the relative observation: 21 features
    cfg = json.loads((run / "config.json").read_text())  # the flexible scenarios' learning aids
    env = cfg["env"]
    assert env["shield"] == 3 and env["rewards"]["progress"] == 0.005 and env["observation"] == "relative"
    assert env["rewards"]["shape_nominal"] == -0.5 and cfg["dqn"]["lr"] == 0.003
    nar = m["narrows"]
    assert nar["threshold_px"] == 65.0 and len(nar["passage_width_px"]) == ev["steps"] + 1


def test_formation_learning_aids_from_the_command_line(tmp_path):
    run = tmp_path / "s"
    argv = ["train", "formation", "--scenario", "fig14a", "--episodes", "200", "--quiet", "--out", str(run)]
    r = run_cli(*argv, "--shield", "0", "--progress", "0", "--observation", "sensors", "--factored")
    assert r.returncode == 0, r.stderr
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["env"]["shield"] == 0 and cfg["env"]["rewards"]["progress"] == 0.0 and cfg["dqn"]["factored"] == 3
    # 9 paper features + 3 vessels x 7 ranges + 3 guidance features in, 3 vessels x 3 turns out.
    assert json.loads((run / "policy.json").read_text())["network"] == [33, 20, 27, 9]
    r = run_cli("train", "single", "--shield", "2", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "unrecognized arguments: --shield" in r.stderr


def test_formation_cli_errors(tmp_path):
    r = run_cli("train", "formation", "--scenario", "fig10a", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "single scenario" in r.stderr
    r = run_cli("train", "single", "--mode", "fixed", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "--mode" in r.stderr
    r = run_cli("train", "formation", "--preset", "table2-fixed", "--mode", "flexible", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "fixed shape" in r.stderr


def test_tensorboard_option_without_the_extra_fails_before_writing(tmp_path):
    import importlib.util

    if importlib.util.find_spec("tensorboard") is not None:
        r = run_cli(
            "train",
            "single",
            "--scenario",
            "fig10d",
            "--episodes",
            "50",
            "--tensorboard",
            "--quiet",
            "--out",
            str(tmp_path / "tb"),
        )
        assert r.returncode == 0 and any((tmp_path / "tb" / "tensorboard").iterdir())
        return
    r = run_cli("train", "single", "--scenario", "fig10d", "--tensorboard", "--out", str(tmp_path / "tb"))
    assert r.returncode == 2 and "pip install" in r.stderr
    assert not (tmp_path / "tb").exists()


def test_init_from_checks_the_network_shape(tmp_path):
    src = tmp_path / "src"
    r = run_cli("train", "single", "--scenario", "fig10d", "--episodes", "50", "--quiet", "--out", str(src))
    assert r.returncode == 0, r.stderr
    r = run_cli(
        "train",
        "single",
        "--scenario",
        "fig10c",
        "--episodes",
        "50",
        "--quiet",
        "--init-from",
        str(src),
        "--out",
        str(tmp_path / "dst"),
    )  # 30 px/step uses the 12-13 network, src has 8-13
    assert r.returncode == 2 and "--init-from" in r.stderr and "shape" in r.stderr
    r = run_cli(
        "train",
        "single",
        "--scenario",
        "fig10d",
        "--episodes",
        "50",
        "--quiet",
        "--init-from",
        str(src),
        "--out",
        str(tmp_path / "ok"),
    )
    assert r.returncode == 0, r.stderr


def test_formation_clearance_is_the_closest_vessels_in_px_and_m(tmp_path):
    from usvnav.evaluation.evaluate import evaluate_run

    run = tmp_path / "f"
    r = run_cli(
        "train", "formation", "--map", "plymouth", "--speed", "20", "--episodes", "100", "--quiet", "--out", str(run)
    )
    assert r.returncode == 0, r.stderr
    ev, grid = evaluate_run(run)
    m = ev["metrics"]
    assert m["min_clearance_px"] == min(v["min_clearance_px"] for v in m["vessels"].values())
    assert m["min_clearance_m"] == pytest.approx(m["min_clearance_px"] * grid.metres_per_px)


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["plan", "rl", "--map", "simple", "--depart-h", "3"], "--depart-h"),
        (["plan", "time-optimal", "--map", "portsmouth", "--speed-kn", "5"], "--speed-kn"),
        (["plan", "fmm", "--map", "simple", "--current", "uniform:1,0"], "--current"),
        (["plan", "astar", "--map", "simple", "--lookahead", "4"], "--lookahead"),
        (["plan", "rl", "--map", "simple", "--wind", "5,90"], "--wind"),
    ],
)
def test_plan_refuses_an_option_its_method_does_not_use(argv, flag, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    why = " (the vessel sails at its own speed)" if argv[1] == "time-optimal" else ""
    assert err == f"usvnav: error: {flag}: not an option of {argv[1]} planning{why}"


def test_only_the_chosen_command_is_built_and_every_one_has_its_summary():
    from usvnav.cli import COMMANDS, build_parser
    from usvnav.cli.common import SUMMARIES

    assert set(SUMMARIES) == set(COMMANDS)
    full = build_parser()
    sub = next(a for a in full._actions if a.dest == "command")
    assert [c.dest for c in sub._choices_actions] == list(COMMANDS)
    assert {c.dest: c.help for c in sub._choices_actions} == SUMMARIES
    r = run_cli("--help")
    assert r.returncode == 0 and all(f"    {name}" in r.stdout for name in COMMANDS)
    probe = (
        "import sys\nfrom usvnav.cli import build_parser\nbuild_parser('plan')\n"
        "print(sorted(m for m in ('torch', 'usvnav.training.config', 'usvnav.envs') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"  # `usvnav plan ...` parses without importing training, the envs or torch


def test_the_vessel_choices_of_the_command_line_are_the_models():
    from usvnav.cli.common import VESSEL_CHOICES
    from usvnav.sea.vessel import VESSELS

    assert VESSEL_CHOICES == tuple(VESSELS)


def test_plan_takes_the_goal_area_in_metres_or_px(tmp_path):
    from usvnav.maps import load_map

    out = tmp_path / "p.json"
    assert main(["plan", "fmm", "--map", "plymouth", "--goal-half-m", "300", "--json", str(out)]) == 0
    mpp = load_map("plymouth").metres_per_px
    assert json.loads(out.read_text())["goal_half"] == pytest.approx(300.0 / mpp)
    assert main(["plan", "fmm", "--map", "simple", "--goal-half-m", "30"]) == 2  # no scale: px only
    assert main(["plan", "fmm", "--map", "plymouth", "--goal-half", "5", "--goal-half-m", "30"]) == 2
