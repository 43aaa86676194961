"""usvnav SAC against Stable-Baselines3 SAC on the same scenario and settings, in one run.

Both learners get the same SAC: the networks (two hidden ReLU layers of ``--hidden``, actor and twin critics),
Adam with one learning rate, gamma, batch, tau, the entropy temperature tuned towards -1 from the same start,
the same uniform-random warm-up, the same replay capacity, the same continuous action (a heading change of at
most 60 deg as a fraction in [-1, 1]) on the same MDP (``usvnav/SingleUSV-v0`` with a ``Box`` action), and the
same replay ratio (sample-gradients per env step): one update of ``batch`` every ``envs`` env steps.

* ``usvnav``: the shipped loop (``usvnav train single --algo sac``): ``envs`` vessels in lockstep in one batched
  core, one batched forward pass per step, one update per vector step;
* ``sb3-1env``: SB3 on one env, ``train_freq=envs, gradient_steps=1`` (SB3's usual collection);
* ``sb3-vec``: SB3 on ``envs`` envs in a ``DummyVecEnv``, ``train_freq=1, gradient_steps=1`` (SB3's own
  vectorised collection).

Each run trains for ``--steps`` env steps (no early stop, so every learner does the same work) with the same
greedy evaluation from the scenario start every ``--eval-every`` env steps; the time to solve is the wall time
when ``--solved-evals`` consecutive evaluations first arrived collision-free (evaluation time excluded from
neither). Torch uses ``--threads`` threads in every learner.

Usage (needs ``pip install -e .[bench]``)::

    python benchmarks/sac_vs_sb3.py --scenario fig10a --seeds 0,1,2 --steps 40000 [--json F] [--md F]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.machine import cpu_model


def _settings(scenario: str, hidden: tuple[int, int] | None) -> Any:
    """The scenario's SAC settings, with ``hidden`` layers instead of its default ones when given."""
    from dataclasses import replace

    from usvnav.experiments.scenarios import scenario_config

    cfg = scenario_config(scenario, algo="sac", population=1)  # one learner's rate against SB3's one learner
    return cfg if hidden is None else replace(cfg, sac=replace(cfg.sac, sac_hidden=hidden))


def sb3_run(
    scenario: str, seed: int, steps: int, eval_every: int, solved_evals: int, vec: bool, hidden: tuple[int, int] | None
) -> dict[str, Any]:
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    import usvnav  # noqa: F401
    from usvnav.envs import SINGLE_ID

    cfg = _settings(scenario, hidden)
    sac, env_kw = cfg.sac, {"map": cfg.map, "speed": cfg.env.speed, "max_episode_steps": cfg.env.max_steps,
                            "continuous": True}  # fmt: skip
    starts = {"random_start": cfg.env.random_start, "random_start_share": cfg.env.random_start_share}
    n_envs = cfg.num_envs if vec else 1
    env = make_vec_env(SINGLE_ID, n_envs=n_envs, seed=seed, env_kwargs={**env_kw, **starts})
    eval_env = gym.make(SINGLE_ID, **env_kw)  # the scenario start

    class Evaluate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next_eval, self.streak = eval_every, 0
            self.t0 = time.perf_counter()
            self.solved_at: tuple[int, float] | None = None

        def _on_step(self) -> bool:
            if self.num_timesteps < self.next_eval:
                return True
            self.next_eval += eval_every
            obs, _ = eval_env.reset(seed=0)
            ok = False
            for _ in range(cfg.env.max_steps):
                action, _ = self.model.predict(obs, deterministic=True)
                obs, _, term, trunc, info = eval_env.step(action)
                if term or trunc:
                    ok = bool(info["success"])
                    break
            self.streak = self.streak + 1 if ok else 0
            if self.streak >= solved_evals and self.solved_at is None:
                self.solved_at = (self.num_timesteps, time.perf_counter() - self.t0)
            return True

    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=sac.sac_lr,
        buffer_size=cfg.memory,
        learning_starts=cfg.learning_starts,
        batch_size=sac.sac_batch_size,
        tau=sac.tau,
        gamma=sac.sac_gamma,
        train_freq=1 if vec else cfg.num_envs,
        gradient_steps=1,
        ent_coef=f"auto_{sac.init_alpha}",
        target_entropy="auto",
        seed=seed,
        device="cpu",
        policy_kwargs={"net_arch": list(sac.sac_hidden), "activation_fn": torch.nn.ReLU},
    )
    cb = Evaluate()
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=cb)
    wall = time.perf_counter() - t0
    return _row("sb3-vec" if vec else "sb3-1env", seed, model.num_timesteps, wall, cb.solved_at,
                sac.sac_batch_size / cfg.num_envs)  # fmt: skip


def usvnav_run(
    scenario: str,
    seed: int,
    steps: int,
    eval_every: int,
    solved_evals: int,
    threads: int,
    hidden: tuple[int, int] | None,
) -> dict[str, Any]:
    from usvnav.training.loop import train

    cfg = _settings(scenario, hidden)
    from dataclasses import replace

    cfg = replace(
        cfg,
        seed=seed,
        eval_every=eval_every,
        solved_evals=0,
        max_env_steps=steps,
        episodes=10**9,
        torch_threads=threads,
    )
    out = Path(tempfile.mkdtemp(prefix="usvnav-sac-"))
    t0 = time.perf_counter()
    s = train(cfg, out, progress=False)
    wall = time.perf_counter() - t0
    solved_at = None
    streak = 0
    for e in s.evals:  # the first streak of solved_evals successes, as the SB3 callback counts it
        streak = streak + 1 if e["solves"] else 0
        if streak >= solved_evals:
            solved_at = (e["env_steps"], e["wall_s"])
            break
    return _row("usvnav", seed, s.env_steps, wall, solved_at, cfg.replay_ratio)


def _row(learner: str, seed: int, steps: int, wall: float, solved: tuple[int, float] | None, ratio: float) -> dict:
    return {
        "learner": learner,
        "seed": seed,
        "env_steps": steps,
        "wall_s": wall,
        "env_steps_per_s": steps / wall,
        "replay_ratio": ratio,
        "solve_env_steps": solved[0] if solved else None,
        "solve_wall_s": solved[1] if solved else None,
        "cpu": cpu_model(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fig10a")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--steps", type=int, default=40_000, help="env steps per run (every learner the same)")
    ap.add_argument("--eval-every", type=int, default=5_000)
    ap.add_argument("--solved-evals", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="torch threads of every learner")
    ap.add_argument("--learners", default="usvnav,sb3-1env,sb3-vec")
    ap.add_argument("--hidden", type=int, nargs=2, metavar=("H1", "H2"), help="hidden layers (default: the scenario's)")
    ap.add_argument("--json", type=Path, help="write all rows here")
    ap.add_argument("--md", type=Path, help="write the summary table here (Markdown)")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    seeds = [int(s) for s in args.seeds.split(",")]
    learners = args.learners.split(",")
    hidden = tuple(args.hidden) if args.hidden else None
    rows: list[dict[str, Any]] = []
    for seed in seeds:
        for learner in learners:
            if learner == "usvnav":
                row = usvnav_run(
                    args.scenario, seed, args.steps, args.eval_every, args.solved_evals, args.threads, hidden
                )
            else:
                vec = learner == "sb3-vec"
                row = sb3_run(args.scenario, seed, args.steps, args.eval_every, args.solved_evals, vec, hidden)
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    net = "-".join(map(str, _settings(args.scenario, hidden).sac.sac_hidden))
    lines = [
        f"scenario {args.scenario}, seeds {seeds}, {args.steps:,} env steps per run, {net} networks, "
        f"{args.threads} torch thread(s), "
        f"{cpu_model()}; solved = {args.solved_evals} consecutive greedy arrivals "
        f"(evaluated every {args.eval_every:,} env steps)",
        "",
        "| learner | replay ratio | env steps/s (median, min-max) | x usvnav's speed | solved | time to solve s "
        "(median) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    base = {r["seed"]: r["env_steps_per_s"] for r in rows if r["learner"] == "usvnav"}
    for learner in learners:
        rs = [r for r in rows if r["learner"] == learner]
        sps = np.array([r["env_steps_per_s"] for r in rs])
        ratio = np.array([base[r["seed"]] / r["env_steps_per_s"] for r in rs]) if base else np.array([np.nan])
        solved = [r["solve_wall_s"] for r in rs if r["solve_wall_s"] is not None]
        tts = f"{np.median(solved):.1f}" if len(solved) == len(rs) else f"{len(solved)}/{len(rs)} solved"
        speed = "1" if learner == "usvnav" else f"1/{np.median(ratio):.1f} ({ratio.min():.1f}-{ratio.max():.1f})"
        lines.append(
            f"| {learner} | {rs[0]['replay_ratio']:g} | {np.median(sps):,.0f} ({sps.min():,.0f}-{sps.max():,.0f}) | "
            f"{speed} | {len(solved)}/{len(rs)} | {tts} |"
        )
    text = "\n".join(lines) + "\n"
    print("\n" + text)
    if args.md:
        args.md.write_text(text)


if __name__ == "__main__":
    main()
