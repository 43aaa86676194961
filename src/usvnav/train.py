"""The training loop: where the batched environment, the DQN agent and logging meet.

:func:`train` is the whole of Algorithm 2 in one function (collect, learn, log, evaluate). N vessels are stepped in
lockstep by the batched core; one forward pass picks all N actions; ``updates_per_step`` gradient updates follow
each vector step, so the replay ratio (sample-gradients per env step) is
``batch_size * updates_per_step / num_envs``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from usvnav.dqn import DQNAgent, DQNConfig, ReplayMemory
from usvnav.dqn.presets import paper_preset_for, preset
from usvnav.envs.rewards import SingleRewardConfig
from usvnav.envs.single import OBS_DIM, SINGLE_ACTIONS_DEG, SingleUSVConfig, SingleUSVCore
from usvnav.maps import DEFAULT_MAP, load_map
from usvnav.maps.io import atomic_write_bytes

METRICS_COLUMNS = ("episode", "steps", "return", "success", "collision", "wall_s")


@dataclass(frozen=True)
class TrainConfig:
    """A fully resolved training run; written to ``RUN/config.json``."""

    kind: str = "single"
    """"single" (one USV) or "formation" (three USVs)."""
    map: str = DEFAULT_MAP
    """Named map or path to a .png/.npy map."""
    speed: float = 50.0
    """Surge speed in px per step."""
    preset: str = "usvnav"
    """The preset the values came from ("usvnav" = the defaults here)."""
    episodes: int = 40_000
    """Episode budget; training stops earlier once solved (see ``solved_evals``)."""
    seed: int = 0
    """Seed of every random number in the run."""
    num_envs: int = 32
    """Vessels (episodes) stepped in lockstep."""
    updates_per_step: int = 4
    """Gradient updates after each vector step."""
    memory: int = 20_000
    """Replay memory capacity in transitions."""
    epsilon: float = 0.1
    """Exploration rate (fixed, as in the paper), or the final rate of a linear schedule."""
    epsilon_start: float | None = None
    """If set, epsilon decays linearly from this value to ``epsilon`` over ``epsilon_decay_steps`` env steps."""
    epsilon_decay_steps: int = 0
    """Length of the epsilon schedule in env steps."""
    learning_starts: int = 1_000
    """Env steps collected before the first gradient update."""
    max_steps: int = 150
    """Episode truncation length in steps."""
    eval_every: int = 5_000
    """Env steps between greedy evaluations from the scenario start."""
    solved_evals: int = 3
    """Stop once this many consecutive greedy evaluations reach the goal collision-free (0: use the whole budget)."""
    random_start: bool = False
    """Train from random safe starts instead of the scenario start."""
    rewards: SingleRewardConfig = field(default_factory=SingleRewardConfig)
    """Reward coefficients."""
    dqn: DQNConfig = field(default_factory=DQNConfig)
    """Learner hyperparameters."""

    def __post_init__(self) -> None:
        if self.kind != "single":
            raise ValueError(f"kind must be 'single' (formations are not implemented yet), got {self.kind!r}")
        for name in ("episodes", "num_envs", "updates_per_step", "memory", "max_steps", "eval_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        for name in ("learning_starts", "solved_evals", "epsilon_decay_steps", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name} must be a non-negative integer, got {v!r}")
        if not (isinstance(self.epsilon, int | float) and 0.0 <= self.epsilon <= 1.0):
            raise ValueError(f"epsilon must be a number in [0, 1], got {self.epsilon!r}")
        if self.epsilon_start is not None and not (0.0 <= self.epsilon_start <= 1.0):
            raise ValueError(f"epsilon_start must be in [0, 1], got {self.epsilon_start!r}")
        if isinstance(self.speed, bool) or not (
            isinstance(self.speed, int | float) and math.isfinite(self.speed) and self.speed > 0
        ):
            raise ValueError(f"speed must be a positive number of px per step, got {self.speed!r}")

    @property
    def replay_ratio(self) -> float:
        """Sample-gradients per env step."""
        return self.dqn.batch_size * self.updates_per_step / self.num_envs

    def env_config(self) -> SingleUSVConfig:
        return SingleUSVConfig(
            speed=float(self.speed), max_steps=self.max_steps, rewards=self.rewards, random_start=self.random_start
        )

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["dqn"]["hidden"] = list(self.dqn.hidden)
        return d

    @staticmethod
    def from_json(d: dict[str, Any]) -> TrainConfig:
        """Rebuild from ``config.json``; unknown keys or bad values raise ValueError naming them."""
        if not isinstance(d, dict):
            raise ValueError("config must be a JSON object")
        d = dict(d)
        known = {f.name for f in fields(TrainConfig)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"config has unknown key(s) {sorted(unknown)}")
        d["rewards"] = _sub(SingleRewardConfig, d.get("rewards", {}), "rewards")
        dq = dict(d.get("dqn", {}))
        if "hidden" in dq:
            dq["hidden"] = tuple(dq["hidden"]) if isinstance(dq["hidden"], list | tuple) else dq["hidden"]
        d["dqn"] = _sub(DQNConfig, dq, "dqn")
        try:
            return TrainConfig(**d)
        except TypeError as exc:
            raise ValueError(f"config: {exc}") from None


def _sub(cls: Any, d: Any, where: str) -> Any:
    if not isinstance(d, dict):
        raise ValueError(f"config {where!r} must be an object")
    known = {f.name for f in fields(cls)}
    unknown = set(d) - known
    if unknown:
        raise ValueError(f"config {where!r} has unknown key(s) {sorted(unknown)}")
    return cls(**d)


def resolve_config(
    kind: str = "single",
    preset_name: str | None = None,
    **overrides: Any,
) -> TrainConfig:
    """Defaults, then the preset, then explicit overrides (None values are ignored)."""
    overrides = {k: v for k, v in overrides.items() if v is not None}
    speed = float(overrides.get("speed", TrainConfig.speed))
    if preset_name and preset_name != "usvnav":
        p = preset(preset_name)
        if p["kind"] != kind:
            raise ValueError(f"preset {preset_name!r} is for {p['kind']}, not {kind}")
        p.pop("mode", None)
        dq = p.pop("dqn")
        base = replace(TrainConfig(), preset=preset_name, **p, dqn=DQNConfig(**dq), learning_starts=100)
    else:
        # usvnav defaults: the paper's network for this speed, tuned loop settings (see dqn/presets.py).
        paper = preset(paper_preset_for(kind, speed) or "table1-50px")
        dq = dict(paper["dqn"], lr=1e-2, double_dqn=True, target_update=500)
        base = replace(TrainConfig(), preset="usvnav", dqn=DQNConfig(**dq))
    dqn_over = {k: overrides.pop(k) for k in list(overrides) if k in {f.name for f in fields(DQNConfig)}}
    if dqn_over:
        base = replace(base, dqn=replace(base.dqn, **dqn_over))
    return replace(base, kind=kind, **overrides)


# --------------------------------------------------------------------------- evaluation used during training
def greedy_rollout(core: SingleUSVCore, agent: DQNAgent) -> tuple[bool, bool, int, np.ndarray]:
    """Greedy episode from the scenario start on a 1-env core (no auto-reset). Returns success, collision,
    steps and the path ``(steps + 1, 3)`` of ``(x, y, phi)``, start first."""
    core.reset_envs(np.arange(1), start=core.scenario.start)
    path = [(core.x[0], core.y[0], core.phi[0])]
    for t in range(core.config.max_steps):
        out = core.step(agent.greedy(core.observe()))
        path.append((core.x[0], core.y[0], core.phi[0]))
        if out.terminated[0] or out.truncated[0]:
            return bool(out.success[0]), bool(out.collision[0]), t + 1, np.array(path)
    return False, False, core.config.max_steps, np.array(path)  # pragma: no cover - truncation ends the loop


# --------------------------------------------------------------------------------------------- progress
class _Progress:
    """A live line (rich) on a terminal; a plain line every ~10 s otherwise (CI logs)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.enabled = enabled
        self.total = total
        self.tty = enabled and sys.stderr.isatty()
        self._last_plain = 0.0
        self._bar: Any = None
        if self.tty:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._bar = Progress(
                TextColumn("[bold]train"),
                BarColumn(),
                TextColumn("{task.completed}/{task.total} ep"),
                TextColumn("{task.fields[stats]}"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                transient=False,
            )
            self._bar.start()
            self._task = self._bar.add_task("train", total=total, stats="")

    def update(self, episodes: int, stats: str) -> None:
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(self._task, completed=min(episodes, self.total), stats=stats)
        elif time.perf_counter() - self._last_plain > 10.0:
            self._last_plain = time.perf_counter()
            print(f"train {episodes}/{self.total} ep  {stats}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()


@dataclass
class TrainSummary:
    """What a finished run reports (also written to ``RUN/summary.json``)."""

    solved: bool
    episodes: int
    env_steps: int
    updates: int
    wall_s: float
    env_steps_per_s: float
    replay_ratio: float
    first_solved_env_steps: int | None
    evals: list[dict[str, Any]]


def train(
    cfg: TrainConfig, out_dir: str | Path, progress: bool = True, max_env_steps: int | None = None
) -> TrainSummary:
    """Train a DQN policy and write the run directory (config, metrics, policy, figures).

    ``max_env_steps`` caps the run in env steps as well as episodes (benchmarks give learners equal budgets).
    """
    out = Path(out_dir)
    if (out / "config.json").exists():
        raise FileExistsError(f"run directory {out} already holds a run (config.json); choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    grid = load_map(cfg.map)
    env_cfg = cfg.env_config()
    core = SingleUSVCore(grid, cfg.num_envs, env_cfg)
    eval_core = SingleUSVCore(grid, 1, replace(env_cfg, random_start=False), autoreset=False)
    atomic_write_bytes(out / "config.json", (json.dumps(cfg.to_json(), indent=2) + "\n").encode())

    seeds = np.random.SeedSequence(cfg.seed).spawn(3)
    rng_agent, rng_act, rng_replay = (np.random.default_rng(s) for s in seeds)
    agent = DQNAgent(OBS_DIM, SINGLE_ACTIONS_DEG.size, cfg.dqn, rng_agent)
    memory = ReplayMemory(cfg.memory, OBS_DIM)
    obs = core.reset(seed=cfg.seed)

    ep_return = np.zeros(cfg.num_envs)
    ep_len = np.zeros(cfg.num_envs, np.int64)
    recent_ret: deque[float] = deque(maxlen=1000)
    recent_succ: deque[float] = deque(maxlen=1000)
    metrics_buf = io.StringIO()
    writer = csv.writer(metrics_buf)
    writer.writerow(METRICS_COLUMNS)
    metrics_path = out / "metrics.csv"
    metrics_file = open(metrics_path, "w", newline="")  # noqa: SIM115 - closed in finally

    episodes = env_steps = 0
    streak = 0
    evals: list[dict[str, Any]] = []
    first_solved: int | None = None
    best_policy: dict[str, np.ndarray] | None = None
    next_eval = cfg.eval_every
    bar = _Progress(cfg.episodes, progress)
    t0 = time.perf_counter()
    solved = False
    try:
        while episodes < cfg.episodes and (max_env_steps is None or env_steps < max_env_steps):
            # ---- collect: one batched forward pass, one batched env step
            eps = cfg.epsilon
            if cfg.epsilon_start is not None and cfg.epsilon_decay_steps > 0:
                frac = min(env_steps / cfg.epsilon_decay_steps, 1.0)
                eps = cfg.epsilon_start + frac * (cfg.epsilon - cfg.epsilon_start)
            actions = agent.act(obs, eps, rng_act)
            step = core.step(actions)
            memory.add(obs, actions, step.reward, step.final_obs, step.terminated)
            obs = step.obs
            env_steps += cfg.num_envs
            ep_return += step.reward
            ep_len += 1

            # ---- log finished episodes
            done = np.flatnonzero(step.terminated | step.truncated)
            if done.size:
                wall = time.perf_counter() - t0
                for i in done:
                    if episodes >= cfg.episodes:
                        break
                    episodes += 1
                    writer.writerow(
                        (
                            episodes,
                            int(ep_len[i]),
                            f"{ep_return[i]:.6g}",
                            int(step.success[i]),
                            int(step.collision[i]),
                            f"{wall:.3f}",
                        )
                    )
                    recent_ret.append(float(ep_return[i]))
                    recent_succ.append(float(step.success[i]))
                ep_return[done] = 0.0
                ep_len[done] = 0

            # ---- learn
            if env_steps >= cfg.learning_starts:
                for _ in range(cfg.updates_per_step):
                    agent.update(memory.sample(cfg.dqn.batch_size, rng_replay))

            # ---- evaluate greedily from the scenario start
            if env_steps >= next_eval:
                next_eval += cfg.eval_every
                ok, hit, n, path = greedy_rollout(eval_core, agent)
                evals.append(
                    {
                        "env_steps": env_steps,
                        "episodes": episodes,
                        "wall_s": time.perf_counter() - t0,
                        "success": ok,
                        "collision": hit,
                        "steps": n,
                    }
                )
                if ok:
                    best_policy = agent.online.state_dict()
                    first_solved = first_solved if first_solved is not None else env_steps
                streak = streak + 1 if ok else 0
                metrics_file.write(metrics_buf.getvalue())
                metrics_file.flush()
                metrics_buf.seek(0)
                metrics_buf.truncate()
                rate = env_steps / max(time.perf_counter() - t0, 1e-9)
                mean_ret = float(np.mean(recent_ret)) if recent_ret else float("nan")
                succ = float(np.mean(recent_succ)) if recent_succ else 0.0
                bar.update(
                    episodes,
                    f"{rate:,.0f} steps/s  return(1k) {mean_ret:.2f}  success(1k) {succ:.0%}  "
                    f"greedy {'ok' if ok else 'x'} ({streak})",
                )
                if cfg.solved_evals and streak >= cfg.solved_evals:
                    solved = True
                    break
    finally:
        metrics_file.write(metrics_buf.getvalue())
        metrics_file.close()
        bar.close()
    wall = time.perf_counter() - t0
    policy = agent.online.state_dict() if solved or best_policy is None else best_policy
    save_policy(out, policy, cfg, agent, env_steps, episodes)
    summary = TrainSummary(
        solved,
        episodes,
        env_steps,
        agent.updates,
        wall,
        env_steps / max(wall, 1e-9),
        cfg.replay_ratio,
        first_solved,
        evals,
    )
    atomic_write_bytes(out / "summary.json", (json.dumps(asdict(summary), indent=2) + "\n").encode())
    return summary


def save_policy(
    out: Path, tensors: dict[str, np.ndarray], cfg: TrainConfig, agent: DQNAgent, env_steps: int, episodes: int
) -> None:
    """``policy.safetensors`` (the online network, torch ``nn.Sequential`` names) + ``policy.json``. No pickle."""
    from safetensors.numpy import save

    meta = {
        "format": "usvnav-policy-1",
        "kind": cfg.kind,
        "preset": cfg.preset,
        "map": cfg.map,
        "speed": cfg.speed,
        "network": [agent.obs_dim, *cfg.dqn.hidden, agent.n_actions],
        "activation": "relu",
        "env_steps": env_steps,
        "episodes": episodes,
        "updates": agent.updates,
    }
    blob = save(
        {k: np.ascontiguousarray(v) for k, v in tensors.items()}, metadata={k: json.dumps(v) for k, v in meta.items()}
    )
    atomic_write_bytes(out / "policy.safetensors", blob)
    atomic_write_bytes(out / "policy.json", (json.dumps(meta, indent=2) + "\n").encode())
