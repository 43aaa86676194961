"""Where the wall time of ``usvnav train generalist`` goes: one training run's time split into its phases, per
thread, on the machine it runs on (its CPU model printed with the table).

The run is the shipped generalist's (``usvnav train generalist``: 256 vessels, 2 updates of 256 per vector step,
the dueling 256-256 network) cut to ``--env-steps`` env steps, with exactly one greedy evaluation (at the end) and
one checkpoint. Every phase is timed exclusively (a phase inside another is taken out of the outer one; the
evaluation keeps what it calls, its own env steps and forward passes, as evaluation), on three clocks: wall time,
the CPU time of the loop's own thread (``time.thread_time``), and the CPU time of every other thread of the
process (torch's intra-op workers, numba's ray-caster workers: process CPU minus the loop thread's). The phases:

* ``env step``: the vessels' move, collision, goal and reward (``GeneralistCore.step`` outside sensing);
* ``sensing``: the range fan, the shield's lookahead and the observation (``GeneralistCore._sense``), restarts'
  sensing included;
* ``restarts``: new missions for the episodes that ended (outside their sensing);
* ``action selection``: the batched forward pass and epsilon-greedy draw (``Session.explore``);
* ``replay insert`` / ``replay sampling``: ``ReplayMemory.add_step`` / ``ReplayMemory.sample``;
* ``update``: the gradient steps (``agent.update``: targets, loss, backward, clipping, Adam);
* ``logging``: the episode log (``EpisodeLog.record``) and the progress line;
* ``evaluation`` and ``checkpoint``: one each, measured, and extrapolated to the full run (15 evaluations, one
  checkpoint per ``checkpoint_every_s``);
* ``loop``: what is left (the loop's own Python between the phases).

The "full run" columns scale each per-step phase to the shipped run's 15 M env steps (the updates start after
``learning_starts``, as in the run). ``--compare PATH`` runs the same budget on another checkout's ``src`` (today's
code, say) in a subprocess after this one, so the two tables come from the same machine in the same command.

Usage::

    python benchmarks/training_budget.py [--env-steps 400000] [--seed 0] [--compare /path/to/other/src]
        [--out docs/results/training_budget.md]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

PHASES = (
    "env step",
    "sensing",
    "restarts",
    "action selection",
    "replay insert",
    "replay sampling",
    "update",
    "logging",
    "evaluation",
    "checkpoint",
    "loop",
)
PER_STEP = ("env step", "sensing", "restarts", "action selection", "replay insert", "logging", "loop")
"""Phases paid on every vector step (scaled by env steps); replay sampling and the update are paid per update."""
FULL_ENV_STEPS = 15_000_000
EVALS_IN_FULL_RUN = 15


class Clock:
    """Exclusive wall / own-thread CPU / process CPU per phase: a phase's time excludes the phases it calls,
    except inside an absorbing phase (the evaluation), which keeps everything it calls."""

    def __init__(self) -> None:
        self.totals = {p: [0.0, 0.0, 0.0] for p in (*PHASES, "startup")}
        self.calls = dict.fromkeys((*PHASES, "startup"), 0)
        self.stack: list[list[Any]] = []
        self.absorbing = 0

    @staticmethod
    def now() -> tuple[float, float, float]:
        return time.perf_counter(), time.thread_time(), time.process_time()

    @contextlib.contextmanager
    def phase(self, name: str, absorb: bool = False) -> Iterator[None]:
        if self.absorbing:
            yield
            return
        start = self.now()
        frame = [name, [0.0, 0.0, 0.0]]  # the time of the phases inside it
        self.stack.append(frame)
        self.absorbing += absorb
        try:
            yield
        finally:
            self.absorbing -= absorb
            self.stack.pop()
            spent = [b - a for a, b in zip(start, self.now(), strict=True)]
            for k in range(3):
                self.totals[name][k] += spent[k] - frame[1][k]
                if self.stack:
                    self.stack[-1][1][k] += spent[k]
            self.calls[name] += 1


def wrap(owner: Any, attr: str, clock: Clock, name: str, absorb: bool = False) -> None:
    inner: Callable[..., Any] = getattr(owner, attr)

    def timed(*args: Any, **kwargs: Any) -> Any:
        with clock.phase(name, absorb):
            return inner(*args, **kwargs)

    setattr(owner, attr, timed)


def warm_up() -> None:
    """Compile (or load from numba's cache) the env's kernels on a small core before anything is timed: a
    checkout measured for the first time (``--compare``) would otherwise count seconds of compiling as sensing."""
    import numpy as np

    from usvnav.envs.generalist import GeneralistConfig, GeneralistCore
    from usvnav.maps.procedural import generated_map

    core = GeneralistCore([generated_map(0, size=128)], 4, GeneralistConfig(goals_per_map=1, mission_px=(30.0, 150.0)))
    core.reset(seed=0)
    for _ in range(3):
        core.step(np.argmax(core.mask, axis=1))


def measure(env_steps: int, seed: int, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train ``usvnav train generalist``'s config (with ``overrides``) for ``env_steps`` env steps, every phase
    timed; the budget."""
    import numba
    import torch

    from usvnav.envs.generalist import GeneralistCore
    from usvnav.learners.common.replay import ReplayMemory
    from usvnav.training import loop
    from usvnav.training.config import resolve_config

    warm_up()
    clock = Clock()
    settings = {**(overrides or {}), "seed": seed, "eval_every": env_steps, "max_env_steps": env_steps}
    cfg = resolve_config("generalist", None, settings)
    wrap(GeneralistCore, "step", clock, "env step")
    wrap(GeneralistCore, "_sense", clock, "sensing")
    wrap(GeneralistCore, "_restart", clock, "restarts")
    wrap(loop.Session, "explore", clock, "action selection")
    wrap(ReplayMemory, "add_step", clock, "replay insert")
    wrap(ReplayMemory, "sample", clock, "replay sampling")
    wrap(loop.EpisodeLog, "record", clock, "logging")
    wrap(loop.Reporter, "on_eval", clock, "logging")
    wrap(loop.GreedyEvaluator, "evaluate", clock, "evaluation", absorb=True)
    wrap(loop.Session, "save", clock, "checkpoint")
    learner_types = set()
    real_make = loop.make_learner

    def make_learner(*args: Any, **kwargs: Any) -> Any:
        agent = real_make(*args, **kwargs)
        if type(agent) not in learner_types:
            learner_types.add(type(agent))
            wrap(type(agent), "update", clock, "update")
        return agent

    loop.make_learner = make_learner
    wrap(loop.Session, "__init__", clock, "startup")  # maps, atlas, mission pools, networks: not the loop
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        with clock.phase("loop"):
            summary = loop.train(cfg, Path(tmp) / "run", progress=False, checkpoint_every_s=1e9)
        wall = time.perf_counter() - t0
    startup = clock.totals.pop("startup")[0]
    try:
        from usvnav.machine import cpu_model

        cpu: str | None = cpu_model()
    except ImportError:  # --compare with a checkout from before usvnav.machine: the parent names the CPU
        cpu = None
    return {
        "cpu": cpu,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "numba_threads": numba.get_num_threads(),
        "settings": overrides or {},
        "hidden": list(cfg.dqn.hidden),
        "num_envs": cfg.num_envs,
        "updates_per_step": cfg.updates_per_step,
        "batch_size": cfg.batch_size,
        "learning_starts": cfg.learning_starts,
        "env_steps": summary.env_steps,
        "updates": summary.updates,
        "startup_s": startup,
        "train_wall_s": wall - startup,
        "phases": {
            p: {"wall_s": t[0], "thread_cpu_s": t[1], "other_cpu_s": t[2] - t[1], "calls": clock.calls[p]}
            for p, t in clock.totals.items()
        },  # fmt: skip
        "checkpoint_every_s": 60.0,
        "update_floor": update_floor(int(cfg.env.obs_dim), 13, cfg.dqn),
    }


def update_floor(obs_dim: int, n_actions: int, dqn: Any, repeats: int = 50, rounds: int = 5) -> list[dict[str, float]]:
    """The run's update alone (``dqn``: its learner's config) on random batches, at 1 and 2 torch threads, beside
    the matmul rate of its largest product (batch x hidden x hidden): how far the update is from its arithmetic
    floor, and what a second thread buys (medians of ``rounds`` interleaved rounds)."""
    import numpy as np
    import torch

    from usvnav.learners.common.replay import Batch
    from usvnav.learners.dqn.torch_agent import TorchDQNAgent

    rng = np.random.default_rng(0)
    h0, h1 = dqn.hidden
    batch_size = dqn.batch_size
    layer = obs_dim * h0 + h0 * h1 + h1 * (n_actions + 1)  # multiply-adds per row of one forward pass
    flops = 2 * batch_size * layer * 5  # target and online on s', online on s, and its backward (2 passes)
    batches = [
        Batch(rng.random((batch_size, obs_dim), np.float32), rng.integers(0, n_actions, batch_size),
              rng.random(batch_size, np.float32), rng.random((batch_size, obs_dim), np.float32),
              np.zeros(batch_size, np.float32), rng.random((batch_size, n_actions)) > 0.2,
              np.full(batch_size, 0.98**3, np.float32))
        for _ in range(20)
    ]  # fmt: skip
    before = torch.get_num_threads()
    agent = TorchDQNAgent(obs_dim, n_actions, dqn, rng)
    x, w = torch.randn(batch_size, h0), torch.randn(h0, h1)
    timings: dict[int, list[tuple[float, float]]] = {1: [], 2: []}
    for _ in range(rounds):  # the thread counts interleaved: this VM's speed drifts by tens of percent
        for threads in (1, 2):
            torch.set_num_threads(threads)
            for b in batches[:5]:
                agent.update(b)
            t = time.perf_counter()
            for k in range(repeats):
                agent.update(batches[k % len(batches)])
            update_s = (time.perf_counter() - t) / repeats
            t = time.perf_counter()
            for _ in range(repeats * 5):
                x @ w
            rate = 2 * batch_size * h0 * h1 / ((time.perf_counter() - t) / (repeats * 5))
            timings[threads].append((update_s, rate))
    rows = []
    for threads, got in timings.items():
        update_s, rate = float(np.median([u for u, _ in got])), float(np.median([r for _, r in got]))
        rows.append({"threads": threads, "update_ms": 1e3 * update_s, "gflops": rate / 1e9,
                     "floor_ms": 1e3 * flops / rate})  # fmt: skip
    torch.set_num_threads(before)
    return rows


def full_run(budget: dict[str, Any]) -> dict[str, float]:
    """Each phase's wall seconds scaled to the shipped run (15 M env steps, 15 evaluations, a checkpoint a
    minute)."""
    steps, updates = budget["env_steps"], budget["updates"]
    full_updates = (FULL_ENV_STEPS - budget["learning_starts"]) / budget["num_envs"] * budget["updates_per_step"]
    out = {}
    for p, t in budget["phases"].items():
        if p in PER_STEP:
            out[p] = t["wall_s"] * FULL_ENV_STEPS / steps
        elif p in ("update", "replay sampling"):
            out[p] = t["wall_s"] * full_updates / max(updates, 1)
        elif p == "evaluation":
            out[p] = t["wall_s"] / max(t["calls"], 1) * EVALS_IN_FULL_RUN
    rest = sum(out.values())
    per_ckpt = budget["phases"]["checkpoint"]["wall_s"] / max(budget["phases"]["checkpoint"]["calls"], 1)
    out["checkpoint"] = per_ckpt * (rest / budget["checkpoint_every_s"] + 1)
    return out


def table(budget: dict[str, Any], title: str) -> str:
    full = full_run(budget)
    total, full_total = budget["train_wall_s"], sum(full.values())
    network = "-".join(str(h) for h in budget.get("hidden", (256, 256)))
    lines = [
        f"### {title}",
        "",
        f"{budget['cpu']}; Python {budget['python']}, torch {budget['torch']} ({budget['torch_threads']} threads), "
        f"numba {budget['numba_threads']} threads; N = {budget['num_envs']}, {budget['updates_per_step']} updates "
        f"of {budget['batch_size']} per vector step, a {network} network; {budget['env_steps']:,} env "
        f"steps, {budget['updates']:,} "
        f"updates in {total:.1f} s ({budget['env_steps'] / total:,.0f} env steps/s); building the session "
        f"{budget['startup_s']:.1f} s.",
        "",
        "| phase | wall s | share | loop thread CPU s | other threads CPU s | full run, min | share |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for p in PHASES:
        t = budget["phases"][p]
        lines.append(
            f"| {p} | {t['wall_s']:.2f} | {100 * t['wall_s'] / total:.1f}% | {t['thread_cpu_s']:.2f} | "
            f"{t['other_cpu_s']:.2f} | {full[p] / 60:.2f} | {100 * full[p] / full_total:.1f}% |"
        )
    lines.append(f"| **total** | {total:.2f} | 100% | | | {full_total / 60:.1f} | 100% |")
    lines += ["", "| the update alone | ms per update | matmul GFLOP/s | arithmetic floor, ms |"]
    lines.append("|---|---:|---:|---:|")
    for row in budget["update_floor"]:
        lines.append(f"| {row['threads']} torch thread{'s' if row['threads'] > 1 else ''} | {row['update_ms']:.2f} | "
                     f"{row['gflops']:.1f} | {row['floor_ms']:.2f} |")  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env-steps", type=int, default=400_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--compare", type=Path, help="another checkout's src folder, measured after this one")
    ap.add_argument("--label", default="this checkout")
    ap.add_argument("--json", action="store_true", help="print the budget as JSON (what --compare reads)")
    ap.add_argument("--out", type=Path, help="also write the tables here (Markdown)")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="a training setting of this checkout's run, e.g. updates_per_step=1 or 'hidden=[128, 128]'",
    )
    args = ap.parse_args()
    overrides = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    budget = measure(args.env_steps, args.seed, overrides)
    if args.json:
        print(json.dumps(budget))
        return
    parts = [table(budget, args.label)]
    if args.compare is not None:
        env = {**os.environ, "PYTHONPATH": str(args.compare.resolve())}
        argv = [sys.executable, __file__, "--env-steps", str(args.env_steps), "--seed", str(args.seed), "--json"]
        done = subprocess.run(argv, env=env, check=True, capture_output=True, text=True)
        other = json.loads(done.stdout.strip().splitlines()[-1])
        other["cpu"] = other["cpu"] or budget["cpu"]  # the same machine, by construction
        parts.append(table(other, f"{args.compare}"))
        ratio = (other["env_steps"] / other["train_wall_s"]) / (budget["env_steps"] / budget["train_wall_s"])
        parts.append(f"\nenv steps/s: this checkout {1 / ratio:.2f} x {args.compare}")
    text = "\n\n".join(parts) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
