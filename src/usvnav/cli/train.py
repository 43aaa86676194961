"""``usvnav train single|formation|generalist``: train a policy into a run directory (:func:`usvnav.api.train`)."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path
from typing import Any

from usvnav.cli.common import EXIT_DIVERGED, EXIT_USAGE, SUMMARIES, CliError, Parser, positive_float
from usvnav.io import WriteError

TASKS = {
    "single": "one USV on one map and mission",
    "formation": "a three-USV leader-follower formation on one map and mission",
    "generalist": "one USV policy for any map and mission (generated maps, range sensors)",
}


def add_parser(sub: Any) -> None:
    t = sub.add_parser("train", help=SUMMARIES["train"])
    kinds = t.add_subparsers(dest="kind", required=True, parser_class=Parser)
    for kind, what in TASKS.items():
        _task_parser(kinds.add_parser(kind, help=f"train {what}"), kind)


def _task_parser(t: argparse.ArgumentParser, kind: str) -> None:
    """The run options, then one flag per setting of the task (:mod:`usvnav.cli.flags`)."""
    from usvnav.cli.flags import add_setting_flags
    from usvnav.envs import ENV_CONFIGS
    from usvnav.experiments.scenarios import SCENARIOS
    from usvnav.training.presets import PRESETS

    if ENV_CONFIGS[kind].uses_map:
        src = t.add_mutually_exclusive_group()
        own = ", ".join(sorted(n for n, sc in SCENARIOS.items() if sc.kind == kind))
        src.add_argument(
            "--scenario",
            choices=sorted(SCENARIOS),
            help=f"a paper experiment (its map, speed and learning aids): {own}",
        )
        src.add_argument("--map", help="named map (usvnav maps list) or a .png/.npy file")
    else:
        t.set_defaults(scenario=None, map=None)
    presets = ["usvnav", *(n for n, p in PRESETS.items() if p["kind"] == kind)]
    t.add_argument("--preset", choices=presets, help="hyperparameter set (default: usvnav)")
    t.add_argument("--out", type=Path, help="run directory to create")
    t.add_argument("--resume", type=Path, metavar="RUN", help="continue an interrupted run from its checkpoint")
    t.add_argument(
        "--accept-config-change",
        action="store_true",
        help="with --resume: train on the run's config.json as edited since its last checkpoint (refused otherwise)",
    )
    t.add_argument(
        "--checkpoint-every",
        type=positive_float,
        default=60.0,
        metavar="SECONDS",
        help="checkpoint interval in seconds (default 60)",
    )
    t.add_argument("--quiet", action="store_true", help="no progress display")
    t.add_argument("--tensorboard", action="store_true", help="also log scalars to RUN/tensorboard")
    settings = t.add_argument_group("settings (a scenario's own apply unless given)")
    t.set_defaults(setting_dests=add_setting_flags(settings, kind))  # type: ignore[arg-type]


def config_of(args: argparse.Namespace) -> Any:
    """The config of ``usvnav train``'s options: :func:`usvnav.api.train_config`, an error naming the flag."""
    from usvnav.api import train_config
    from usvnav.cli.flags import given_settings

    given = given_settings(args, args.setting_dests)
    try:
        return train_config(args.kind, args.scenario, args.preset, **({"map": args.map} | given))
    except ValueError as exc:
        raise CliError(name_the_flag(str(exc), given, args.kind)) from None


def name_the_flag(message: str, given: dict[str, Any], kind: str) -> str:
    """A config error about a setting the user gave starts with that setting's flag."""
    from usvnav.training.config import train_leaves

    name = message.split(" ", 1)[0].rstrip(":")
    if name not in given:
        return message
    flags = {f.name: f.metadata.get("flag", f.name) for _, f, _ in train_leaves(kind)}
    return f"--{flags.get(name, name).replace('_', '-')}: {message}"


def _check_resume(args: argparse.Namespace) -> None:
    from usvnav.cli.flags import given_settings

    given = [f"--{k.replace('_', '-')}" for k in given_settings(args, args.setting_dests) if k != "episodes"]
    given += [f"--{k}" for k in ("scenario", "map", "preset") if vars(args).get(k) is not None]
    if args.out is not None or given:
        raise CliError(f"--resume continues the run with its own config; drop {', '.join(given) or '--out'}")


def run(args: argparse.Namespace) -> int:
    from usvnav.api import train
    from usvnav.training import checkpoint as ckpt
    from usvnav.training.loop import TrainingDiverged, TrainingInterrupted
    from usvnav.training.population import MemberFailed

    if args.resume is not None:
        _check_resume(args)
        target, run_dir, resume = args.kind, args.resume, True
        settings = {"episodes": args.episodes}
    else:
        if args.accept_config_change:
            raise CliError("--accept-config-change goes with --resume RUN (a new run has no checkpoint to compare)")
        if args.out is None:
            raise CliError("--out RUN_DIR is required (or --resume RUN to continue a run)")
        target, run_dir, resume, settings = config_of(args), args.out, False, {}
        grid = target.load_grid() if target.env.uses_map else None
        if grid is not None and grid.scenario is None:
            raise CliError(
                f"map {grid.name!r} has no mission: give --start X Y HEADING_DEG and --goal X Y "
                "[--goal-half PX] (px; or a sidecar NAME.json with a 'scenario' beside the map file)"
            )
    kind = args.kind
    # --accept-config-change is part of the resume: accepted under the run's writer lock once its checkpoint is
    # checked and restored, recorded by the next checkpoint; a refused resume leaves the checkpoint as it was.
    accepting = ckpt.accepting_config_change(run_dir) if args.accept_config_change else contextlib.nullcontext()
    try:
        with accepting:
            result = train(target, run_dir, resume=resume, progress=not args.quiet,
                           checkpoint_every_s=args.checkpoint_every, tensorboard=args.tensorboard,
                           **settings)  # fmt: skip
    except TrainingInterrupted as exc:
        print(f"usvnav: {exc}; continue with: usvnav train {kind} --resume {run_dir}", file=sys.stderr)
        return 128 + exc.signum
    except TrainingDiverged as exc:
        print(f"usvnav: error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except MemberFailed as exc:  # the other members stopped after their checkpoints
        print(f"usvnav: error: {exc}; continue with: usvnav train {kind} --resume {run_dir}", file=sys.stderr)
        return EXIT_DIVERGED if exc.kind == "TrainingDiverged" else EXIT_USAGE
    except (OSError, WriteError) as exc:  # a full disk, a vanished folder: every file is written atomically
        if isinstance(exc, FileExistsError | FileNotFoundError | PermissionError) or os.environ.get("USVNAV_DEBUG"):
            raise
        if isinstance(exc, WriteError):
            what = str(exc)
        else:
            what = f"cannot write the run{f' ({exc.filename})' if exc.filename else ''}: {exc.strerror or exc}"
        if has_checkpoint(Path(run_dir)):
            raise CliError(
                f"{what}; its last checkpoint and the metrics rows before it are intact (continue with: usvnav train "
                f"{kind} --resume {run_dir})"
            ) from None
        raise CliError(f"{what}; no checkpoint was written, so there is nothing to resume") from None
    print_trained(result)
    return 0


def has_checkpoint(run: Path) -> bool:
    """Whether the run directory ``run`` holds a checkpoint to resume from (a population's: any member's)."""
    from usvnav.training.checkpoint import FILENAME
    from usvnav.training.population import MEMBERS

    return (run / FILENAME).is_file() or any((run / MEMBERS).glob(f"*/{FILENAME}"))


def print_trained(run: Any) -> None:
    """What ``usvnav train`` prints of a finished run: the verdict, the budget used, the greedy rollout."""
    from usvnav.cli.runs import describe

    s = run.summary
    verdict = "solved" if s["solved"] else "not solved within the budget"
    if s.get("members"):  # the kept member's verdict and episodes; steps and time over the whole population
        verdict += f" (kept member {s['member']} of a population of {len(s['members'])}; its episodes)"
    print(
        f"{verdict}: {s['episodes']} episodes, {s['env_steps']} env steps, {s['wall_s']:.1f} s "
        f"({s['env_steps_per_s']:,.0f} env steps/s, replay ratio {s['replay_ratio']:g})"
    )
    print(f"greedy rollout: {describe(run.evaluation)}")
    print(f"run directory: {run.path}")
