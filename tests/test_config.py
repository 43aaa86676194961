"""The typed configuration: settings by name, the JSON round trip, scenarios as data, generated flags."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from usvnav.cli import build_parser
from usvnav.cli.flags import field_docs
from usvnav.cli.train import config_of
from usvnav.envs import ENV_CONFIGS
from usvnav.experiments.scenarios import SCENARIOS, scenario_config
from usvnav.training.config import (
    CONFIG_FORMAT,
    TASK_DEFAULT,
    TrainConfig,
    apply_settings,
    learner_env,
    resolve_config,
    setting_paths,
    train_leaves,
)


@pytest.mark.parametrize("kind", sorted(ENV_CONFIGS))
def test_setting_names_are_unique_and_documented(kind):
    paths = setting_paths(kind)
    leaves = list(train_leaves(kind))
    assert len(paths) == len(leaves)  # no name stands for two fields
    undocumented = [path for path, f, owner in leaves if not field_docs(owner).get(f.name)]
    assert not undocumented, undocumented


@pytest.mark.parametrize("kind", sorted(ENV_CONFIGS))
def test_the_dataclass_defaults_are_what_the_command_line_trains(kind):
    # One meaning of "default": the config built in Python with no arguments is the run `usvnav train KIND`
    # resolves with no flags (the paper's values are presets).
    cli = config_of(build_parser().parse_args(["train", kind]))
    assert TrainConfig(env=ENV_CONFIGS[kind]()) == cli
    assert not [f.name for f in dataclasses.fields(cli) if getattr(cli, f.name) is TASK_DEFAULT]
    if kind == "single":
        assert TrainConfig() == cli
        from usvnav.learners.dqn import DQNConfig

        assert cli.dqn == DQNConfig() and (cli.dqn.lr, cli.dqn.double_dqn, cli.dqn.target_update) == (1e-2, True, 500)


@pytest.mark.parametrize("kind", ["single", "formation"])
def test_the_sac_defaults_are_what_the_command_line_trains(kind):
    cli = config_of(build_parser().parse_args(["train", kind, "--algo", "sac"]))
    assert TrainConfig(env=learner_env(ENV_CONFIGS[kind](), "sac"), algo="sac") == cli
    assert cli.updates_per_step == 1 and cli.keep_best and cli.population == 8 and cli.env.random_start


def test_the_paper_presets_are_the_papers_tables_not_the_defaults():
    paper = resolve_config("single", "table1-50px")
    assert (paper.dqn.lr, paper.dqn.double_dqn, paper.dqn.target_update, paper.num_envs) == (0.007, False, 3000, 1)
    assert resolve_config("single", "table1-30px").dqn.hidden == (12, 13)
    assert TrainConfig(env=ENV_CONFIGS["single"](speed=30.0)).dqn.hidden == (12, 13)  # Table 1's network for 30 px


def test_an_explicit_value_wins_over_the_task_default():
    cfg = TrainConfig(env=ENV_CONFIGS["formation"](), memory=20_000, episodes=7)
    assert (cfg.memory, cfg.episodes, cfg.num_envs) == (20_000, 7, 32)
    assert TrainConfig(env=ENV_CONFIGS["formation"]()).memory == 100_000


@pytest.mark.parametrize("kind", sorted(ENV_CONFIGS))
def test_json_round_trip(kind):
    cfg = resolve_config(kind, None, {"seed": 4, "lr": 0.02, "max_steps": 99, "hidden": (7, 9)})
    d = cfg.to_json()
    assert d["format"] == CONFIG_FORMAT and d["kind"] == kind and d["env"]["max_steps"] == 99
    assert TrainConfig.from_json(json.loads(json.dumps(d))) == cfg


def test_settings_by_name_or_path_land_in_the_nested_configs():
    cfg = resolve_config("formation", None, {"shield": 3, "env.rewards.progress": 0.005, "lr": 0.02, "episodes": 7})
    assert cfg.env.shield == 3 and cfg.env.rewards.progress == 0.005 and cfg.dqn.lr == 0.02 and cfg.episodes == 7
    with pytest.raises(ValueError, match="unknown setting 'shield' for a single run"):
        resolve_config("single", None, {"shield": 3})
    with pytest.raises(ValueError, match="unknown setting"):
        apply_settings(cfg, {"dqn.shield": 3})  # a real name under the wrong path


def test_the_usvnav_network_follows_the_speed_and_presets_check_the_task():
    assert resolve_config("single").dqn.hidden == (8, 13)  # 50 px/step: Table 1's 50 px network
    assert resolve_config("single", None, {"speed": 30.0}).dqn.hidden == (12, 13)
    paper = resolve_config("formation", "table2-fixed")
    assert (paper.num_envs, paper.updates_per_step, paper.env.speed, paper.env.mode) == (1, 1, 50.0, "fixed")
    with pytest.raises(ValueError, match="is for single"):
        resolve_config("formation", "table1-30px")
    with pytest.raises(ValueError, match="fixed shape"):
        resolve_config("formation", "table2-fixed", {"mode": "flexible"})


def test_every_scenario_resolves_to_its_own_task():
    for name, sc in SCENARIOS.items():
        cfg = scenario_config(name)
        assert cfg.kind == sc.kind and cfg.map == sc.map and cfg.env.speed == sc.speed
        for key, value in sc.settings.items():
            path = setting_paths(sc.kind)[key].split(".")
            obj = cfg
            for part in path:
                obj = getattr(obj, part)
            assert obj == value, (name, key)
    # the scenario's learning aids, then a user's override
    assert scenario_config("fig14d").env.viability == 25 and scenario_config("fig14d", shield=2).env.shield == 2


def test_every_flexible_scenario_has_the_shape_aids_and_the_paper_mdp_has_none():
    for name, sc in SCENARIOS.items():
        if sc.mode == "flexible":
            cfg = scenario_config(name)
            assert cfg.env.observation == "relative" and cfg.env.rewards.shape_nominal < 0, name
            assert cfg.env.rewards.arrival_in_shape > 0 and cfg.env.shield and cfg.env.rewards.progress > 0, name
    paper = resolve_config("formation", "table4-flexible", {"map": "simple"})
    r = paper.env.rewards
    assert paper.env.observation == "paper" and not paper.env.shield
    assert r.shape_nominal == r.shape_error == r.clearance == r.arrival_in_shape == r.progress == 0.0


def test_sac_adds_the_viability_lattice_to_every_formation_scenario_and_dqn_keeps_them():
    # issue 17: SAC's greedy triangle ran into states the shield's lookahead cannot leave (Fig. 14(b)-(c), 12(b));
    # DQN, whose TD target the shield masks, keeps the scenarios as they are
    for name, sc in SCENARIOS.items():
        if sc.kind != "formation":
            assert scenario_config(name, algo="sac") == scenario_config(name, algo="sac", **sc.settings), name
            continue
        sac, dqn = scenario_config(name, algo="sac").env, scenario_config(name).env
        assert sac.viability == sc.settings.get("viability", 25) and sac.shield >= 1, name
        assert dqn.viability == sc.settings.get("viability", 0), name
        if sc.mode == "flexible":
            assert sac.shield == dqn.shield and sac.shape_shield == dqn.shape_shield, name
    assert scenario_config("fig14b", algo="sac", viability=0).env.viability == 0  # a user's flag still wins
    cli = config_of(build_parser().parse_args(["train", "formation", "--scenario", "fig14b", "--algo", "sac"]))
    assert cli == scenario_config("fig14b", algo="sac")


def test_every_paper_map_flexible_scenario_keeps_and_asks_at_least_3_px_from_land():
    # issue 13: Fig. 14's larger safety margin, at least 3 px on every paper map (the harbours ask none)
    for name in ("fig14a", "fig14b", "fig14c", "fig14d"):
        env = scenario_config(name).env
        assert env.shield_margin >= 3 and env.solve_clearance_px == env.shield_margin, name
    assert scenario_config("fig16").env.shield_margin == scenario_config("fig16").env.solve_clearance_px == 0


def test_flat_legacy_config_with_an_epsilon_schedule_is_refused():
    flat = json.loads((Path(__file__).parent / "data/legacy_runs/single-fig10a/config.json").read_text())
    assert TrainConfig.from_json(flat).env.speed == 30.0
    flat["epsilon_start"] = 1.0
    with pytest.raises(ValueError, match="epsilon_start is no longer supported"):
        TrainConfig.from_json(flat)


def test_frozen_configs_and_their_validation():
    cfg = TrainConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.episodes = 3  # type: ignore[misc]
    with pytest.raises(ValueError, match="mode must be one of 'fixed', 'flexible'"):
        ENV_CONFIGS["formation"](mode="loose")  # type: ignore[arg-type]


def cli(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "usvnav.cli", *argv], capture_output=True, text=True, timeout=120)


def test_generated_flags_name_themselves_in_errors(tmp_path):
    r = cli("train", "formation", "--scenario", "fig14a", "--shield", "9", "--out", str(tmp_path / "a"))
    assert r.returncode == 2 and "--shield: shield must be a lookahead of 0 to 6 steps" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "a").exists()
    r = cli("train", "single", "--envs", "0", "--out", str(tmp_path / "b"))
    assert r.returncode == 2 and "--envs: num_envs must be a positive integer" in r.stderr
    r = cli("train", "single", "--gamma", "abc", "--out", str(tmp_path / "c"))
    assert r.returncode == 2 and "argument --gamma: must be a number" in r.stderr


def test_help_lists_each_setting_with_its_default():
    out = cli("train", "formation", "--help").stdout
    for flag in ("--shield", "--viability-cell", "--progress", "--factored", "--envs", "--hidden", "--min-in-shape"):
        assert flag in out, flag
    text = " ".join(out.split())
    assert "Replay memory capacity in transitions (default: 100000)" in text  # the formation's, not 20000
    assert "--safety-half" not in out and "--safety-half" in cli("train", "single", "--help").stdout
