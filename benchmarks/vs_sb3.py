"""usvnav DQN against Stable-Baselines3 DQN on the same scenario and hyperparameters, in one run.

Both learners get the paper's settings for the scenario (Table 1; Table 2 or 4 for formations, at the
scenario's speed): network, lr, gamma, fixed epsilon 0.1, memory, batch 64, target copy every C = 3000 updates,
RMSProp; and the same greedy evaluation from the scenario start every ``--eval-every`` env steps; "solved" means
collision-free goal arrival in 3 consecutive evaluations. SB3 does one update of 64 per env step (replay ratio 64)
with its fixed Huber loss, no gradient clipping (max_grad_norm huge) and learning_starts 100. usvnav runs twice:

* ``usvnav-paper``: the identical algorithm (1 vessel, 1 update of 64 per env step, Huber loss, plain DQN target),
  so the ratio measures implementation speed alone;
* ``usvnav-default``: the shipped defaults (32 vessels in lockstep, replay ratio 8, Double DQN, squared loss,
  lr 0.01, C = 500; the paper's network), which is what a user gets.

Usage (needs ``pip install -e .[bench]``)::

    python benchmarks/vs_sb3.py --scenario fig10d --seeds 0,1,2 [--sb3-budget 150000]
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


def sb3_run(scenario: str, seed: int, budget: int, eval_every: int, solved_evals: int) -> dict[str, Any]:
    import gymnasium as gym
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    import usvnav  # noqa: F401
    from usvnav.envs import FORMATION_ID, SINGLE_ID
    from usvnav.experiments.scenarios import scenario as get_scenario
    from usvnav.training.presets import paper_preset_for, preset

    torch.set_num_threads(1)
    sc = get_scenario(scenario)
    p = preset(paper_preset_for(sc.kind, sc.speed, sc.mode or "flexible"))
    dq = p["dqn"]
    env_id, extra = (FORMATION_ID, {"mode": sc.mode}) if sc.kind == "formation" else (SINGLE_ID, {})
    env = gym.make(env_id, map=sc.map, speed=sc.speed, max_episode_steps=150, **extra)
    eval_env = gym.make(env_id, map=sc.map, speed=sc.speed, max_episode_steps=150, **extra)

    class Evaluate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.streak = 0
            self.t0 = time.perf_counter()
            self.solved_at: tuple[int, float] | None = None
            self.first_success: int | None = None

        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every:
                return True
            obs, _ = eval_env.reset(seed=0)
            ok = False
            for _ in range(150):
                action, _ = self.model.predict(obs, deterministic=True)
                obs, _, term, trunc, info = eval_env.step(int(action))
                if term or trunc:
                    ok = bool(info["success"])
                    break
            if ok and self.first_success is None:
                self.first_success = self.num_timesteps
            self.streak = self.streak + 1 if ok else 0
            if self.streak >= solved_evals:
                self.solved_at = (self.num_timesteps, time.perf_counter() - self.t0)
                return False
            return True

    model = DQN(
        "MlpPolicy",
        env,
        learning_rate=dq["lr"],
        buffer_size=p["memory"],
        learning_starts=100,
        batch_size=dq["batch_size"],
        gamma=dq["gamma"],
        train_freq=1,
        gradient_steps=1,
        target_update_interval=dq["target_update"],
        exploration_fraction=1e-9,
        exploration_initial_eps=p["epsilon"],
        exploration_final_eps=p["epsilon"],
        max_grad_norm=1e10,
        seed=seed,
        device="cpu",
        policy_kwargs={
            "net_arch": list(dq["hidden"]),
            "activation_fn": torch.nn.ReLU,
            "optimizer_class": torch.optim.RMSprop,
            "optimizer_kwargs": {"alpha": 0.99, "eps": 1e-8},
        },
    )
    cb = Evaluate()
    t0 = time.perf_counter()
    model.learn(total_timesteps=budget, callback=cb)
    wall = time.perf_counter() - t0
    steps = model.num_timesteps
    return {
        "learner": "sb3",
        "seed": seed,
        "solved": cb.solved_at is not None,
        "env_steps": steps,
        "wall_s": wall,
        "env_steps_per_s": steps / wall,
        "replay_ratio": 64.0,
        "solve_wall_s": cb.solved_at[1] if cb.solved_at else None,
        "solve_env_steps": cb.solved_at[0] if cb.solved_at else None,
        "cpu": cpu_model(),
    }


def usvnav_run(
    scenario: str, seed: int, variant: str, eval_every: int, solved_evals: int, budget_steps: int | None
) -> dict[str, Any]:
    from usvnav.experiments.scenarios import scenario as get_scenario
    from usvnav.experiments.scenarios import scenario_config
    from usvnav.training.loop import train

    sc = get_scenario(scenario)
    common = {"seed": seed, "eval_every": eval_every, "solved_evals": solved_evals}
    if variant == "paper":
        from usvnav.training.presets import paper_preset_for

        name = paper_preset_for(sc.kind, sc.speed, sc.mode or "flexible")
        cfg = scenario_config(scenario, name, loss="huber", max_steps=150, **common)
    else:
        cfg = scenario_config(scenario, None, **common)
    out = Path(tempfile.mkdtemp(prefix=f"usvnav-{variant}-"))
    t0 = time.perf_counter()
    s = train(cfg, out, progress=False, max_env_steps=budget_steps)
    wall = time.perf_counter() - t0
    return {
        "learner": f"usvnav-{variant}",
        "seed": seed,
        "solved": s.solved,
        "env_steps": s.env_steps,
        "wall_s": wall,
        "env_steps_per_s": s.env_steps_per_s,
        "replay_ratio": cfg.replay_ratio,
        "solve_wall_s": wall if s.solved else None,
        "solve_env_steps": s.env_steps if s.solved else None,
        "cpu": cpu_model(),
    }


def fmt(v: float | None, spec: str = ",.0f") -> str:
    return "-" if v is None else format(v, spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fig10d")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--sb3-budget", type=int, default=150_000, help="env steps SB3 may use per seed")
    ap.add_argument("--eval-every", type=int, default=5_000)
    ap.add_argument("--solved-evals", type=int, default=3)
    ap.add_argument("--json", help="write all rows here")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    rows: list[dict[str, Any]] = []
    for seed in seeds:
        for variant in ("default", "paper"):
            rows.append(
                usvnav_run(
                    args.scenario,
                    seed,
                    variant,
                    args.eval_every,
                    args.solved_evals,
                    args.sb3_budget if variant == "paper" else None,
                )
            )
            print(json.dumps(rows[-1]), flush=True)
        rows.append(sb3_run(args.scenario, seed, args.sb3_budget, args.eval_every, args.solved_evals))
        print(json.dumps(rows[-1]), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))

    print(
        f"\nscenario {args.scenario}, seeds {seeds}, evaluation every {args.eval_every} env steps, "
        f"solved = {args.solved_evals} consecutive greedy successes, SB3 budget {args.sb3_budget:,} env steps, "
        f"{cpu_model()}"
    )
    print("| learner | replay ratio | env steps/s (mean) | solved | time to solve s (median) | env steps to solve |")
    print("|---|---:|---:|---:|---:|---:|")
    summary: dict[str, dict[str, Any]] = {}
    for learner in ("usvnav-default", "usvnav-paper", "sb3"):
        rs = [r for r in rows if r["learner"] == learner]
        sps = float(np.mean([r["env_steps_per_s"] for r in rs]))
        # An unsolved run counts as its whole wall time: the median is then a lower bound.
        tts = float(np.median([r["solve_wall_s"] if r["solved"] else r["wall_s"] for r in rs]))
        steps = [r["solve_env_steps"] for r in rs if r["solved"]]
        n_solved = sum(r["solved"] for r in rs)
        summary[learner] = {"sps": sps, "tts": tts, "all_solved": n_solved == len(rs)}
        bound = "" if n_solved == len(rs) else " (>= : unsolved runs count their full time)"
        print(
            f"| {learner} | {rs[0]['replay_ratio']:g} | {sps:,.0f} | {n_solved}/{len(rs)} | {tts:,.1f}{bound} | "
            f"{fmt(float(np.median(steps)) if steps else None)} |"
        )
    sb3 = summary["sb3"]
    for learner in ("usvnav-default", "usvnav-paper"):
        u = summary[learner]
        qual = "" if sb3["all_solved"] else " (lower bound: SB3 did not always solve)"
        print(
            f"{learner}: {u['sps'] / sb3['sps']:.1f}x SB3 env steps/s; "
            f"{sb3['tts'] / u['tts']:.1f}x faster to solve{qual}"
        )


if __name__ == "__main__":
    main()
