"""The training loop: where the batched environment, the DQN agent and logging meet.

:func:`train` is the whole of Algorithm 2 in one function (collect, learn, log, evaluate). N vessels are stepped in
lockstep by the batched core; one forward pass picks all N actions; ``updates_per_step`` gradient updates follow
each vector step, so the replay ratio (sample-gradients per env step) is
``batch_size * updates_per_step / num_envs``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from usvnav.dqn import DQNAgent, DQNConfig, ReplayMemory
from usvnav.dqn.presets import paper_preset_for, preset
from usvnav.envs.formation import FormationConfig, FormationCore, FormationRewardConfig, pair_distances
from usvnav.envs.rewards import SingleRewardConfig
from usvnav.envs.single import SingleUSVConfig, SingleUSVCore
from usvnav.maps import DEFAULT_MAP, OccupancyGrid, load_map
from usvnav.maps.io import atomic_write_bytes

Core = SingleUSVCore | FormationCore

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
    safety_half: int = 10
    """Half-size (px) of the single USV's safety square (10 = the paper's 21 x 21 px; smaller for coarse real maps)."""
    rewards: SingleRewardConfig = field(default_factory=SingleRewardConfig)
    """Reward coefficients of the single USV."""
    mode: str = "flexible"
    """Formation shape mode, "fixed" or "flexible" (formations only)."""
    formation_rewards: FormationRewardConfig = field(default_factory=FormationRewardConfig)
    """Reward coefficients of the formation (formations only)."""
    min_in_shape: float = 0.9
    """Fixed-shape formations count as solved only with all pair distances in range on this fraction of steps."""
    n_step: int = 1
    """n-step returns: each transition's target sums n discounted rewards before bootstrapping (1: the paper)."""
    shield: int = 0
    """Formation safety shield lookahead in steps (0: off; :class:`usvnav.envs.formation.FormationConfig`)."""
    viability: int = 0
    """Horizon of the shield's per-vessel viability table (0: off; :mod:`usvnav.envs.viability`)."""
    viability_cell: float = 3.0
    """Cell size (px) of the viability lattice (see ``FormationConfig.viability_cell``)."""
    progress_metric: str = "geodesic"
    """Distance-to-go of the formation's progress term: "geodesic" or "turning" (see ``FormationConfig``)."""
    observation: str = "paper"
    """Formation observation: "paper" (SPEC 4's 9 features) or "sensors" (plus range sensors and guidance;
    :class:`usvnav.envs.formation.FormationConfig`)."""
    init_from: str | None = None
    """Start from the policy of another run directory (same network shape), e.g. a flexible formation from a
    fixed-shape one: a curriculum. None: random initialisation."""
    dqn: DQNConfig = field(default_factory=DQNConfig)
    """Learner hyperparameters."""

    def __post_init__(self) -> None:
        if self.kind not in ("single", "formation"):
            raise ValueError(f"kind must be 'single' or 'formation', got {self.kind!r}")
        if self.mode not in ("fixed", "flexible"):
            raise ValueError(f"mode must be 'fixed' or 'flexible', got {self.mode!r}")
        if self.observation not in ("paper", "sensors"):
            raise ValueError(f"observation must be 'paper' or 'sensors', got {self.observation!r}")
        if self.observation != "paper" and self.kind != "formation":
            raise ValueError("observation 'sensors' applies to formations only")
        if (self.shield or self.viability) and self.kind != "formation":
            raise ValueError("the shield applies to formations only")
        if not 0.0 <= self.min_in_shape <= 1.0:
            raise ValueError(f"min_in_shape must be in [0, 1], got {self.min_in_shape!r}")
        for name in ("episodes", "num_envs", "updates_per_step", "memory", "max_steps", "eval_every", "n_step"):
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

    def env_config(self) -> SingleUSVConfig | FormationConfig:
        if self.kind == "formation":
            return FormationConfig(
                mode=self.mode,
                speed=float(self.speed),
                max_steps=self.max_steps,
                rewards=self.formation_rewards,
                random_start=self.random_start,
                observation=self.observation,
                shield=self.shield,
                viability=self.viability,
                viability_cell=float(self.viability_cell),
                progress_metric=self.progress_metric,
            )
        return SingleUSVConfig(
            speed=float(self.speed),
            max_steps=self.max_steps,
            rewards=self.rewards,
            random_start=self.random_start,
            safety_half=self.safety_half,
        )

    def make_core(self, grid: OccupancyGrid, num_envs: int, evaluation: bool = False) -> Core:
        """The batched core of this run (``evaluation``: one env, scenario start, no auto-reset)."""
        env_cfg = self.env_config()
        if evaluation:
            env_cfg = replace(env_cfg, random_start=False)
        cls = FormationCore if self.kind == "formation" else SingleUSVCore
        return cls(grid, num_envs, env_cfg, autoreset=not evaluation)  # type: ignore[arg-type]

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["dqn"]["hidden"] = list(self.dqn.hidden)
        return d

    @staticmethod
    def from_json(d: Any) -> TrainConfig:
        """Rebuild from ``config.json``; unknown keys or bad values raise ValueError naming them."""
        cfg: TrainConfig = from_dict(TrainConfig, d, "config")
        return cfg


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Check one JSON value against a field's annotation (the dataclass validates ranges afterwards)."""
    import types
    import typing

    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(value, inner, where)
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"{where} must be a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{where} must be a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple) or len(value) != len(args):
            raise ValueError(f"{where} must be a list of {len(args)} values, got {value!r}")
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    raise TypeError(f"no JSON rule for {tp!r}")  # pragma: no cover - a field type this module does not use


def from_dict(cls: Any, d: Any, where: str) -> Any:
    """Build a frozen config dataclass from parsed JSON, naming the first bad key or value."""
    import typing

    if not isinstance(d, dict):
        raise ValueError(f"{where} must be a JSON object, got {type(d).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(d) - names, key=str)
    if unknown:
        raise ValueError(f"{where} has unknown key(s) {unknown}")
    kwargs = {k: _coerce(v, hints[k], f"{where}.{k}") for k, v in d.items()}
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def resolve_config(
    kind: str = "single",
    preset_name: str | None = None,
    **overrides: Any,
) -> TrainConfig:
    """Defaults, then the preset, then explicit overrides (None values are ignored)."""
    overrides = {k: v for k, v in overrides.items() if v is not None}
    speed = float(overrides.get("speed", TrainConfig.speed if kind == "single" else 30.0))
    if preset_name and preset_name != "usvnav":
        p = preset(preset_name)
        if p["kind"] != kind:
            raise ValueError(f"preset {preset_name!r} is for {p['kind']}, not {kind}")
        if "mode" in p and overrides.get("mode", p["mode"]) != p["mode"]:
            raise ValueError(f"preset {preset_name!r} is for the {p['mode']} shape, not {overrides['mode']}")
        dq = p.pop("dqn")
        base = replace(TrainConfig(), preset=preset_name, **p, dqn=DQNConfig(**dq), learning_starts=100)
    else:
        # usvnav defaults: the paper's network for this speed, tuned loop settings (see dqn/presets.py).
        paper = preset(paper_preset_for(kind, speed, overrides.get("mode", "flexible")) or "table1-50px")
        dq = dict(paper["dqn"], lr=1e-2, double_dqn=True, target_update=500)
        base = replace(TrainConfig(), preset="usvnav", dqn=DQNConfig(**dq))
        if kind == "formation":  # 27 joint actions and 9 features: a larger memory and budget (Tables 2, 4)
            base = replace(base, memory=100_000, episodes=200_000, speed=30.0)
    if "progress" in overrides:
        if kind != "formation":
            raise ValueError("the progress reward term applies to formations only")
        base = replace(base, formation_rewards=replace(base.formation_rewards, progress=overrides.pop("progress")))
    dqn_over = {k: overrides.pop(k) for k in list(overrides) if k in {f.name for f in fields(DQNConfig)}}
    if dqn_over:
        base = replace(base, dqn=replace(base.dqn, **dqn_over))
    return replace(base, kind=kind, **overrides)


def scenario_config(name: str, preset_name: str | None = None, **overrides: Any) -> TrainConfig:
    """The resolved config of a named paper scenario (map, kind, speed, mode, exploring starts) plus overrides."""
    from usvnav.scenarios import scenario

    sc = scenario(name)
    base: dict[str, Any] = {
        "map": sc.map,
        "speed": sc.speed,
        "mode": sc.mode,
        "random_start": sc.random_start or None,
        "progress": sc.progress,
        "observation": sc.observation,
        "shield": sc.shield,
        "viability": sc.viability,
        "viability_cell": sc.viability_cell,
        "progress_metric": sc.progress_metric,
    }
    return resolve_config(sc.kind, preset_name, **{**base, **overrides})


# --------------------------------------------------------------------------- evaluation used during training
class Rollout(NamedTuple):
    """A greedy episode from the scenario start."""

    success: bool
    collision: bool
    steps: int
    path: np.ndarray
    """(steps + 1, vessels, 3) poses ``(x, y, phi)``, start first."""
    actions: np.ndarray
    """(steps,) action indices taken."""

    def in_shape_fraction(self, core: Core) -> float:
        """Fraction of poses (start included) with every pair distance in range (formations; 1.0 otherwise)."""
        if not isinstance(core, FormationCore):
            return 1.0
        d = pair_distances(self.path[:, :, 0], self.path[:, :, 1])
        return float(core.pairs_in_range(d).all(axis=1).mean())


def greedy_rollout(core: Core, agent: DQNAgent) -> Rollout:
    """Greedy episode from the scenario start on a 1-env core (no auto-reset)."""
    core.reset_envs(np.arange(1), start=core.scenario.start)

    def pose() -> np.ndarray:
        return np.stack([core.x[0], core.y[0], core.phi[0]], axis=-1).reshape(-1, 3)

    path, actions = [pose()], []
    out = None
    for _ in range(core.config.max_steps):
        a = agent.greedy(core.observe(), _mask(core))
        out = core.step(a)
        path.append(pose())
        actions.append(int(a[0]))
        if out.terminated[0] or out.truncated[0]:
            break
    assert out is not None
    return Rollout(bool(out.success[0]), bool(out.collision[0]), len(actions), np.array(path), np.array(actions))


def _mask(core: Core) -> np.ndarray | None:
    """The shield's allowed actions in the current states (None: not shielded)."""
    return core.mask if isinstance(core, FormationCore) and core.config.shield else None


def _final_mask(core: Core) -> np.ndarray | None:
    return core.final_mask if isinstance(core, FormationCore) and core.config.shield else None


def rollout_solves(cfg: TrainConfig, core: Core, r: Rollout) -> bool:
    """Goal reached collision-free; a fixed-shape formation must also have kept its shape."""
    if not r.success:
        return False
    return not (cfg.kind == "formation" and cfg.mode == "fixed" and r.in_shape_fraction(core) < cfg.min_in_shape)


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


@dataclass
class LoopState:
    """Counters of a training run that a checkpoint must carry (besides arrays and generator states)."""

    episodes: int = 0
    env_steps: int = 0
    streak: int = 0
    next_eval: int = 0
    evals: list[dict[str, Any]] = field(default_factory=list)
    first_solved: int | None = None
    solved: bool = False
    wall_before_s: float = 0.0
    """Wall time spent by earlier processes of this run (a resumed run's clock continues)."""


class _TensorBoard:
    """Scalars for TensorBoard through ``torch.utils.tensorboard`` (optional extra)."""

    @staticmethod
    def check() -> None:
        """Fail before anything is written when the optional dependency is missing."""
        import importlib.util

        if importlib.util.find_spec("tensorboard") is None:
            raise ValueError("TensorBoard logging needs the tensorboard package: pip install 'usvnav[tensorboard]'")

    def __init__(self, logdir: Path) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=str(logdir))

    def log(self, step: int, scalars: dict[str, float]) -> None:
        for k, v in scalars.items():
            if math.isfinite(v):
                self.writer.add_scalar(k, v, step)

    def close(self) -> None:
        self.writer.close()


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C / SIGTERM during training: a checkpoint was written and the run can be resumed."""


def _install_stop_handlers() -> tuple[dict[str, bool], Any]:
    """SIGINT and SIGTERM set a flag the loop checks, so the loop stops between steps, never mid-write."""
    import signal
    import threading

    flag = {"stop": False}
    if threading.current_thread() is not threading.main_thread():
        return flag, None

    def handler(signum: int, frame: Any) -> None:
        flag["stop"] = True

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    return flag, previous


def _restore_handlers(previous: Any) -> None:
    import signal

    if previous:
        for sig, h in previous.items():
            signal.signal(sig, h)


def train(
    cfg: TrainConfig,
    out_dir: str | Path,
    progress: bool = True,
    max_env_steps: int | None = None,
    resume: bool = False,
    checkpoint_every_s: float = 60.0,
    tensorboard: bool = False,
) -> TrainSummary:
    """Train a DQN policy and write the run directory (config, metrics, policy, checkpoint, summary).

    ``resume=True`` continues the run in ``out_dir`` from its checkpoint (``cfg`` must be the run's config, with
    at most a larger ``episodes`` budget). A checkpoint is written every ``checkpoint_every_s`` seconds, at the
    end, and on Ctrl-C or SIGTERM (then :class:`TrainingInterrupted` is raised). ``max_env_steps`` caps the run
    in env steps as well as episodes (benchmarks give learners equal budgets). ``tensorboard=True`` also logs
    the progress scalars to ``RUN/tensorboard`` (needs the ``tensorboard`` extra).
    """
    from usvnav import checkpoint as ckpt

    out = Path(out_dir)
    if not resume and (out / "config.json").exists():
        raise FileExistsError(f"run directory {out} already holds a run (config.json); choose another --out")
    if tensorboard:
        _TensorBoard.check()
    grid = load_map(cfg.map)
    core = cfg.make_core(grid, cfg.num_envs)
    eval_core = cfg.make_core(grid, 1, evaluation=True)

    seeds = np.random.SeedSequence(cfg.seed).spawn(3)
    rng_agent, rng_act, rng_replay = (np.random.default_rng(s) for s in seeds)
    agent = DQNAgent(core.obs_dim, core.n_actions, cfg.dqn, rng_agent)
    if cfg.init_from is not None and not resume:
        _init_from(agent, Path(cfg.init_from))
    memory = ReplayMemory(
        cfg.memory,
        core.obs_dim,
        core.n_actions if _mask(core) is not None else 0,
        n_step=cfg.n_step,
        gamma=cfg.dqn.gamma,
        num_envs=cfg.num_envs,
    )
    ep_return = np.zeros(cfg.num_envs)
    ep_len = np.zeros(cfg.num_envs, np.int64)
    best_policy: dict[str, np.ndarray] | None = None
    metrics_path = out / "metrics.csv"
    if resume:
        loaded = ckpt.load_checkpoint(out, cfg, agent, memory, core, {"act": rng_act, "replay": rng_replay})
        state, obs, best_policy = loaded.state, loaded.obs, loaded.best_policy
        ep_return[...], ep_len[...] = loaded.ep_return, loaded.ep_len
        ckpt.truncate_metrics(metrics_path, state.episodes)
        metrics_file = open(metrics_path, "a", newline="")  # noqa: SIM115 - closed in finally
    else:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(out / "config.json", (json.dumps(cfg.to_json(), indent=2) + "\n").encode())
        obs = core.reset(seed=cfg.seed)
        state = LoopState(next_eval=cfg.eval_every)
        metrics_file = open(metrics_path, "w", newline="")  # noqa: SIM115 - closed in finally
        csv.writer(metrics_file).writerow(METRICS_COLUMNS)
    writer = csv.writer(metrics_file)
    recent_ret: deque[float] = deque(maxlen=1000)
    recent_succ: deque[float] = deque(maxlen=1000)

    def save_checkpoint() -> None:
        metrics_file.flush()
        os.fsync(metrics_file.fileno())  # the checkpoint never counts rows that are not on disk
        state.wall_before_s = wall_now()
        ckpt.save_checkpoint(
            out, state, agent, memory, core, {"act": rng_act, "replay": rng_replay}, obs, ep_return, ep_len, best_policy
        )
        save_policy(out, best_or_current(), cfg, agent, state.env_steps, state.episodes)

    def best_or_current() -> dict[str, np.ndarray]:
        return agent.online.state_dict() if state.solved or best_policy is None else best_policy

    tb = _TensorBoard(out / "tensorboard") if tensorboard else None
    t_start = time.perf_counter()
    wall_offset = state.wall_before_s

    def wall_now() -> float:
        return wall_offset + time.perf_counter() - t_start

    stop, previous_handlers = _install_stop_handlers()
    bar = _Progress(cfg.episodes, progress)
    bar.update(state.episodes, "starting" if not resume else f"resumed at episode {state.episodes}")
    last_ckpt = time.perf_counter()
    steps_at_start = state.env_steps
    try:
        while (
            not state.solved
            and state.episodes < cfg.episodes
            and (max_env_steps is None or state.env_steps < max_env_steps)
        ):
            # ---- collect: one batched forward pass, one batched env step
            eps = cfg.epsilon
            if cfg.epsilon_start is not None and cfg.epsilon_decay_steps > 0:
                frac = min(state.env_steps / cfg.epsilon_decay_steps, 1.0)
                eps = cfg.epsilon_start + frac * (cfg.epsilon - cfg.epsilon_start)
            actions = agent.act(obs, eps, rng_act, _mask(core))
            step = core.step(actions)
            memory.add_step(
                obs, actions, step.reward, step.final_obs, step.terminated, step.truncated, _final_mask(core)
            )
            obs = step.obs
            state.env_steps += cfg.num_envs
            ep_return += step.reward
            ep_len += 1

            # ---- log finished episodes
            done = np.flatnonzero(step.terminated | step.truncated)
            if done.size:
                wall_text = f"{wall_now():.3f}"
                for i in done[: max(cfg.episodes - state.episodes, 0)]:
                    state.episodes += 1
                    row = (
                        state.episodes,
                        int(ep_len[i]),
                        f"{ep_return[i]:.6g}",
                        int(step.success[i]),
                        int(step.collision[i]),
                        wall_text,
                    )
                    writer.writerow(row)
                    recent_ret.append(float(ep_return[i]))
                    recent_succ.append(float(step.success[i]))
                ep_return[done] = 0.0
                ep_len[done] = 0

            # ---- learn
            if state.env_steps >= cfg.learning_starts:
                for _ in range(cfg.updates_per_step):
                    agent.update(memory.sample(cfg.dqn.batch_size, rng_replay))

            # ---- evaluate greedily from the scenario start
            if state.env_steps >= state.next_eval:
                state.next_eval += cfg.eval_every
                ro = greedy_rollout(eval_core, agent)
                ok = rollout_solves(cfg, eval_core, ro)
                state.evals.append(
                    {
                        "env_steps": state.env_steps,
                        "episodes": state.episodes,
                        "wall_s": wall_now(),
                        "success": ro.success,
                        "collision": ro.collision,
                        "steps": ro.steps,
                        "in_shape": ro.in_shape_fraction(eval_core),
                        "solves": ok,
                    }
                )
                if ok:
                    best_policy = agent.online.state_dict()
                    if state.first_solved is None:
                        state.first_solved = state.env_steps
                state.streak = state.streak + 1 if ok else 0
                state.solved = bool(cfg.solved_evals) and state.streak >= cfg.solved_evals
                rate = (state.env_steps - steps_at_start) / max(time.perf_counter() - t_start, 1e-9)
                mean_ret = float(np.mean(recent_ret)) if recent_ret else float("nan")
                succ = float(np.mean(recent_succ)) if recent_succ else 0.0
                bar.update(
                    state.episodes,
                    f"{rate:,.0f} steps/s  return(1k) {mean_ret:.2f}  "
                    f"success(1k) {succ:.0%}  greedy {'ok' if ok else 'x'} ({state.streak})",
                )
                if tb is not None:
                    tb.log(
                        state.env_steps,
                        {
                            "rollout/return_mean_1k": mean_ret,
                            "rollout/success_rate_1k": succ,
                            "train/env_steps_per_s": rate,
                            "train/episodes": state.episodes,
                            "eval/greedy_success": float(ro.success),
                            "eval/greedy_solves": float(ok),
                            "eval/in_shape": ro.in_shape_fraction(eval_core),
                        },
                    )

            if stop["stop"]:
                save_checkpoint()
                raise TrainingInterrupted(f"training interrupted at episode {state.episodes}; checkpoint written")
            if time.perf_counter() - last_ckpt > checkpoint_every_s:
                save_checkpoint()
                last_ckpt = time.perf_counter()
        save_checkpoint()
    finally:
        metrics_file.close()
        bar.close()
        if tb is not None:
            tb.close()
        _restore_handlers(previous_handlers)
    wall = wall_now()
    summary = TrainSummary(
        state.solved,
        state.episodes,
        state.env_steps,
        agent.updates,
        wall,
        (state.env_steps - steps_at_start) / max(time.perf_counter() - t_start, 1e-9),
        cfg.replay_ratio,
        state.first_solved,
        state.evals,
    )
    atomic_write_bytes(out / "summary.json", (json.dumps(asdict(summary), indent=2) + "\n").encode())
    return summary


def _init_from(agent: DQNAgent, run: Path) -> None:
    """Online and target networks from another run's ``policy.safetensors``; clear errors on a mismatch."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    path = run / "policy.safetensors"
    if not path.is_file():
        raise ValueError(f"--init-from {run}: {path} not found")
    try:
        tensors = load_file(str(path))
        agent.online.load_state_dict(tensors)
    except (SafetensorError, OSError) as exc:
        raise ValueError(f"--init-from {run}: not a readable policy ({exc})") from None
    except ValueError as exc:
        raise ValueError(f"--init-from {run}: {exc}") from None
    agent.sync_target()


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
        "network": [int(v) for v in agent.online.sizes],  # the layer widths (9 outputs when factored)
        "n_actions": agent.n_actions,
        "activation": "relu",
        "env_steps": env_steps,
        "episodes": episodes,
        "updates": agent.updates,
    }
    # One metadata key: safetensors stores its metadata map in arbitrary order, so several keys would make two
    # identical policies differ byte for byte.
    blob = save(
        {k: np.ascontiguousarray(v) for k, v in tensors.items()}, metadata={"usvnav": json.dumps(meta, sort_keys=True)}
    )
    atomic_write_bytes(out / "policy.safetensors", blob)
    atomic_write_bytes(out / "policy.json", (json.dumps(meta, indent=2) + "\n").encode())
