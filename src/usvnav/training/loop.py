"""The training loop: where the batched environment, the learner (DQN or SAC) and logging meet.

:func:`train` is Algorithm 2 (collect, learn, evaluate) around a run directory. N vessels are stepped in lockstep
by the batched core; one forward pass picks all N actions (DQN: epsilon-greedy among the allowed ones; SAC: drawn
from its policy, uniform in [-1, 1] before ``learning_starts``); ``updates_per_step`` gradient updates follow each
vector step, so the replay ratio (sample-gradients per env step) is ``batch_size * updates_per_step / num_envs``.
What surrounds the algorithm lives beside it in small objects: :class:`EpisodeLog` (``metrics.csv`` and the
episode accumulators), :class:`GreedyEvaluator` (the periodic greedy rollout, the solved streak and the best
policy), :class:`Reporter` (progress line and TensorBoard) and :class:`StopSignals` (Ctrl-C / SIGTERM).
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from usvnav.envs.core import BatchedCore, StepBatch
from usvnav.io import atomic_write_json
from usvnav.learners.base import Learner
from usvnav.learners.dqn import ReplayMemory
from usvnav.machine import cpu_model
from usvnav.training import checkpoint as ckpt
from usvnav.training import runs
from usvnav.training.checkpoint import LoopState
from usvnav.training.config import TrainConfig
from usvnav.training.learner import make_learner
from usvnav.training.rollout import apply_actions, greedy_missions, greedy_rollout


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
    member: int | None = None
    """A population's (``TrainConfig.population``) kept member; the fields above are its own run's, except
    ``env_steps``, ``updates``, ``wall_s`` and ``env_steps_per_s``, which count the whole population."""
    members: list[dict[str, Any]] | None = None
    """A population's members as ranked (:class:`usvnav.training.population.Ranked`) with their training seconds."""
    cpu: str | None = None
    """The CPU the run (its last session, if resumed) trained on (:func:`usvnav.machine.cpu_model`): its
    times compare only with times on the same CPU. None: a run from before this was recorded."""


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C / SIGTERM during training: a checkpoint was written and the run can be resumed. ``signum``: the
    signal (the command line exits with 128 + it, the shells' convention: 130 for Ctrl-C, 143 for SIGTERM)."""

    def __init__(self, message: str, signum: int) -> None:
        super().__init__(message)
        self.signum = signum


class TrainingDiverged(RuntimeError):
    """The loss or the network's weights became non-finite: training stopped, and nothing was written after the
    last checkpoint (which holds finite weights)."""


def _finite(agent: Learner) -> bool:
    return all(np.isfinite(t).all() for t in agent.tensors().values() if np.issubdtype(t.dtype, np.floating))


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

    ``resume=True`` continues the run in ``out_dir`` from its checkpoint (``cfg`` must be the config the
    checkpoint recorded, with at most another ``episodes`` budget, else
    :class:`usvnav.training.checkpoint.ConfigChanged`; :func:`usvnav.training.checkpoint.accept_config_change`
    records an edited one). A checkpoint is written every ``checkpoint_every_s`` seconds, at the
    end, and on Ctrl-C or SIGTERM (then :class:`TrainingInterrupted` is raised). ``max_env_steps`` caps the run
    in env steps as well as episodes (benchmarks give learners equal budgets). ``tensorboard=True`` also logs
    the progress scalars to ``RUN/tensorboard`` (needs the ``tensorboard`` extra).
    """
    out = Path(out_dir)
    with runs.writer_lock(out, new=not resume):
        if not resume and (out / runs.CONFIG).exists():
            raise FileExistsError(f"run directory {out} already holds a run (config.json); choose another --out")
        if tensorboard:
            Reporter.check_tensorboard()
        if cfg.population > 1:
            each = {
                "max_env_steps": max_env_steps,
                "checkpoint_every_s": checkpoint_every_s,
                "tensorboard": tensorboard,
            }
            return _train_population(cfg, out, progress, resume, each)
        return _train_locked(cfg, out, progress, max_env_steps, resume, checkpoint_every_s, tensorboard)


def _train_population(cfg: TrainConfig, out: Path, progress: bool, resume: bool, each: dict[str, Any]) -> TrainSummary:
    """``cfg.population`` members (:mod:`usvnav.training.population`), each trained by :func:`train` with the arguments
    ``each``, then the kept member's policy and metrics copied to the run directory, so that ``usvnav eval``, plots
    and exports read it as any run."""
    from usvnav.io import atomic_write_bytes, atomic_write_files
    from usvnav.training import population as pop

    if resume:
        if runs.load_config(out) != cfg:  # the CLI resumes with the run's own config (episodes at most larger)
            runs.write_config(out, cfg)
    else:
        runs.write_config(out, cfg)
    state_path = out / pop.STATE
    before = float(_read_json(state_path)["wall_s"]) if resume and state_path.is_file() else 0.0
    t0 = time.perf_counter()

    def report(line: str) -> None:
        if progress:
            print(f"train population: {line}", file=sys.stderr, flush=True)

    # The handlers stay until the summary is written: a signal after the last member finished (while the members
    # are ranked and the kept one copied) interrupts the run as one during training does; --resume then reuses the
    # finished members and ranks them again (one check, before the summary that marks the run finished; the copies
    # before it are atomic and rewritten on resume). Without them the default action killed the process there.
    with StopSignals() as stop:
        try:
            signum, ranked_now = pop.train_members(cfg, out, _member_main, each, resume, stop, report)
        finally:
            atomic_write_json(state_path, {"wall_s": before + time.perf_counter() - t0})
        if signum:
            raise TrainingInterrupted("training interrupted; every running member wrote its checkpoint", signum)
        best, ranked = pop.best_member(cfg, out, ranked_now)
        src = pop.member_dir(out, best.member)
        pair = (runs.POLICY, runs.POLICY_META)  # one unit: policy.json holds the SHA-256 of policy.safetensors
        atomic_write_files({out / name: (src / name).read_bytes() for name in pair})
        atomic_write_bytes(out / runs.METRICS, (src / runs.METRICS).read_bytes())
        summary = _population_summary(out, best, ranked, kept_wall=before + time.perf_counter() - t0)
        if stop.requested:
            raise TrainingInterrupted("training interrupted; every member had finished", stop.requested)
        atomic_write_json(out / runs.SUMMARY, asdict(summary))
    report(f"kept member {best.member} (seed {best.seed}) of {cfg.population}")
    return summary


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8"))


def _population_summary(out: Path, best: Any, ranked: list[Any], kept_wall: float) -> TrainSummary:
    """The population run's summary: the kept member's training record, env steps and updates over every member,
    the whole population's wall time ``kept_wall``."""
    from usvnav.training import population as pop

    sums = [_read_json(pop.member_dir(out, r.member) / runs.SUMMARY) for r in ranked]
    kept = sums[best.member]
    steps = sum(int(s["env_steps"]) for s in sums)
    members = [{**r._asdict(), "wall_s": s["wall_s"]} for r, s in zip(ranked, sums, strict=True)]
    return TrainSummary(
        kept["solved"], kept["episodes"], steps, sum(int(s["updates"]) for s in sums), kept_wall,
        steps / max(kept_wall, 1e-9), kept["replay_ratio"], kept["first_solved_env_steps"], kept["evals"], best.member,
        members, cpu_model(),
    )  # fmt: skip


def _member_main(cfg: TrainConfig, out: Path, resume: bool, queue: Any, k: int, **kwargs: Any) -> None:
    """One population member's process: an ordinary run; a failure is put on ``queue`` as ``(k, kind, text)``."""
    try:
        _ = train(cfg, out, progress=False, resume=resume, **kwargs)
    except TrainingInterrupted as exc:
        queue.put((k, "interrupted", str(exc)))
        raise SystemExit(128 + exc.signum) from None
    except Exception as exc:  # noqa: BLE001 -- reported by the parent, one line
        queue.put((k, type(exc).__name__, str(exc)))
        raise SystemExit(1) from None


def _train_locked(
    cfg: TrainConfig,
    out: Path,
    progress: bool,
    max_env_steps: int | None,
    resume: bool,
    checkpoint_every_s: float,
    tensorboard: bool,
) -> TrainSummary:
    if cfg.uses_torch:  # before the maps and pools are built: a wrong device fails in a moment
        from usvnav.learners.common.tensors import check_device

        check_device(cfg.device)
    s = Session(cfg, out, resume)
    state, agent, core, memory = s.state, s.agent, s.core, s.memory
    reporter = Reporter(cfg, out, progress, tensorboard, state, resume)
    obs, mask, masked = s.obs, core.mask, core.shielded
    step_budget = min(max_env_steps or math.inf, cfg.max_env_steps or math.inf)
    last_ckpt = time.perf_counter()
    try:
        with StopSignals() as stop:
            while (
                not (state.solved and not cfg.keep_best)
                and state.episodes < cfg.episodes
                and (state.env_steps < step_budget)
            ):
                # ---- collect: one batched forward pass, one batched env step
                actions = s.explore(obs, mask if masked else None)
                step = apply_actions(core, agent, actions)
                final_mask = step.final_mask if masked else None
                memory.add_step(obs, actions, step.reward, step.final_obs, step.terminated, step.truncated, final_mask)
                obs, mask = step.obs, step.mask
                state.env_steps += cfg.num_envs
                s.log.record(step, state, cfg.episodes, s.wall_now())
                # ---- learn
                if state.env_steps >= cfg.learning_starts:
                    s.learn()
                # ---- evaluate greedily from the scenario start
                if state.env_steps >= state.next_eval:
                    state.next_eval += cfg.eval_every
                    entry = s.evaluator.evaluate(agent, state, s.wall_now())
                    reporter.on_eval(state, entry, s.log.recent_stats(), s.env_steps_per_s())
                if stop.requested:
                    s.save(obs)
                    raise TrainingInterrupted(
                        f"training interrupted at episode {state.episodes}; checkpoint written", stop.requested
                    )
                if time.perf_counter() - last_ckpt > checkpoint_every_s:
                    s.save(obs)
                    last_ckpt = time.perf_counter()
            s.save(obs)
    finally:
        s.log.close()
        reporter.close()
    return s.summarise()


class Session:
    """The objects of one training process: the core, agent, replay memory and generators, built fresh or
    restored from the run's checkpoint, with the episode log, the evaluator and the run's clock."""

    def __init__(self, cfg: TrainConfig, out: Path, resume: bool) -> None:
        self.cfg, self.out = cfg, out
        grid = cfg.load_grid() if cfg.env.uses_map else None
        cfg.check_memory(grid.occ.size if grid is not None else 0)  # before the big arrays are allocated
        self.core: BatchedCore = cfg.make_core(grid, cfg.num_envs)
        self.evaluator = GreedyEvaluator(
            cfg.make_core(grid, cfg.eval_envs, evaluation=True), cfg.solved_evals, cfg.keep_best
        )
        rng_agent, self.rng_act, self.rng_replay = (
            np.random.default_rng(s) for s in np.random.SeedSequence(cfg.seed).spawn(3)
        )
        if cfg.uses_torch:
            import torch
            from threadpoolctl import threadpool_limits

            torch.set_num_threads(cfg.torch_threads)
            # numpy's BLAS on one thread whatever torch's: its products here (SAC's acting, 32 rows) are too small
            # to split, and its idle workers spin on the cores torch's threads compute on (measured in
            # docs/measurements/sac.md, "Why SAC's defaults")
            threadpool_limits(1, user_api="blas")
        self.agent = make_learner(cfg, self.core.obs_dim, self.core.n_actions, rng_agent, cfg.device)
        self.continuous = self.agent.continuous
        if cfg.init_from is not None and not resume:
            runs.load_policy_into(self.agent, Path(cfg.init_from) / runs.POLICY, f"--init-from {cfg.init_from}")
            self.agent.sync_target()
        # A continuous learner stores its action vectors; only DQN bootstraps among a shield's allowed actions.
        n_masked = self.core.n_actions if self.core.shielded and not self.continuous else 0
        action_dim = self.core.action_dim if self.continuous else 0
        self.memory = ReplayMemory(
            cfg.memory, self.core.obs_dim, n_masked, cfg.n_step, cfg.gamma, cfg.num_envs, action_dim=action_dim
        )
        if resume:
            loaded = ckpt.load_checkpoint(out, self.agent, self.memory, self.core, self._rngs(), cfg)
            self.state, self.obs, self.evaluator.best_policy = loaded.state, loaded.obs, loaded.best_policy
            self.log = EpisodeLog(out / runs.METRICS, cfg.num_envs, self.state.episodes)
            self.log.ep_return[...], self.log.ep_len[...] = loaded.ep_return, loaded.ep_len
        else:
            out.mkdir(parents=True, exist_ok=True)
            runs.write_config(out, cfg)
            self.obs = self.core.reset(seed=cfg.seed)
            self.state = LoopState(next_eval=cfg.eval_every)
            self.log = EpisodeLog(out / runs.METRICS, cfg.num_envs, None)
        self.saved_at: int | None = self.state.episodes if resume else None
        """The episode count of the last checkpoint this run wrote (None: none yet)."""
        self._t_start = time.perf_counter()
        self._wall_offset = self.state.wall_before_s
        self._steps_at_start = self.state.env_steps

    def learn(self) -> None:
        """``updates_per_step`` updates on batches sampled from the replay memory; a non-finite loss is
        :class:`TrainingDiverged`."""
        cfg = self.cfg
        with np.errstate(all="ignore"):  # a diverging loss is reported here, not as warnings
            for _ in range(cfg.updates_per_step):
                loss = self.agent.update(self.memory.sample(cfg.batch_size, self.rng_replay))
                if not math.isfinite(loss):
                    raise self.diverged(f"the loss became {loss}")

    def summarise(self) -> TrainSummary:
        """The run's :class:`TrainSummary`, also written to ``RUN/summary.json``."""
        state = self.state
        summary = TrainSummary(
            state.solved,
            state.episodes,
            state.env_steps,
            self.agent.updates,
            self.wall_now(),
            self.env_steps_per_s(),
            self.cfg.replay_ratio,
            state.first_solved,
            state.evals,
            cpu=cpu_model(),
        )
        atomic_write_json(self.out / runs.SUMMARY, asdict(summary))
        return summary

    def explore(self, obs: NDArray[np.float32], mask: NDArray[np.bool_] | None) -> NDArray[Any]:
        """The N actions of a collection step: epsilon-greedy (DQN, among ``mask``'s), or drawn from the policy
        (SAC; uniform in [-1, 1] until ``learning_starts`` env steps, as Stable-Baselines3 warms up)."""
        if not self.continuous:
            return self.agent.act(obs, self.cfg.epsilon, self.rng_act, mask)
        if self.state.env_steps < self.cfg.learning_starts:
            return self.rng_act.uniform(-1.0, 1.0, (len(obs), self.core.action_dim)).astype(np.float32)
        return self.agent.act(obs, self.cfg.epsilon, self.rng_act)

    def _rngs(self) -> dict[str, np.random.Generator]:
        return {"act": self.rng_act, "replay": self.rng_replay}

    def wall_now(self) -> float:
        """Seconds of training in this run, earlier processes of a resumed run included."""
        return self._wall_offset + time.perf_counter() - self._t_start

    def env_steps_per_s(self) -> float:
        """Env steps per second of this process."""
        return (self.state.env_steps - self._steps_at_start) / max(time.perf_counter() - self._t_start, 1e-9)

    def diverged(self, what: str) -> TrainingDiverged:
        last = f"episode {self.saved_at}" if self.saved_at is not None else "none written yet"
        return TrainingDiverged(
            f"training diverged at episode {self.state.episodes} ({what}); nothing written after the last "
            f"checkpoint ({last}); try a lower --lr or a --max-grad-norm"
        )

    def save(self, obs: NDArray[np.float32]) -> None:
        """Checkpoint and policy files; the checkpoint never counts ``metrics.csv`` rows that are not on disk.
        Weights that are no longer finite are never written (:class:`TrainingDiverged`)."""
        if not _finite(self.agent):
            raise self.diverged("the network's weights are no longer finite")
        self.log.sync()
        self.state.wall_before_s = self.wall_now()
        best = self.evaluator.best_policy
        ckpt.save_checkpoint(
            self.out, self.state, self.agent, self.memory, self.core, self._rngs(), obs,
            self.log.ep_return, self.log.ep_len, best, self.cfg,
        )  # fmt: skip
        policy = self.evaluator.kept_policy(self.agent, self.state)
        runs.save_policy(self.out, policy, self.cfg, self.agent, self.state.env_steps, self.state.episodes)
        self.saved_at = self.state.episodes


class EpisodeLog:
    """``metrics.csv`` (one row per finished episode) and the N running episodes' return and length."""

    def __init__(self, path: Path, num_envs: int, resume_at: int | None) -> None:
        self.ep_return = np.zeros(num_envs)
        self.ep_len = np.zeros(num_envs, np.int64)
        self._recent_ret: deque[float] = deque(maxlen=1000)
        self._recent_succ: deque[float] = deque(maxlen=1000)
        if resume_at is not None:
            ckpt.truncate_metrics(path, resume_at)
            self._file = open(path, "a", newline="")  # noqa: SIM115 - closed in close()
        else:
            self._file = open(path, "w", newline="")  # noqa: SIM115 - closed in close()
            csv.writer(self._file).writerow(runs.METRICS_COLUMNS)
        self._writer = csv.writer(self._file)

    def record(self, step: StepBatch, state: LoopState, budget: int, wall_s: float) -> None:
        """Add the step's rewards; write a row per episode that ended (up to the episode budget)."""
        self.ep_return += step.reward
        self.ep_len += 1
        done = np.flatnonzero(step.terminated | step.truncated)
        if not done.size:
            return
        wall_text = f"{wall_s:.3f}"
        for i in done[: max(budget - state.episodes, 0)]:
            state.episodes += 1
            ret, succ = float(self.ep_return[i]), step.success[i]
            row = (state.episodes, int(self.ep_len[i]), f"{ret:.6g}", int(succ), int(step.collision[i]), wall_text)
            self._writer.writerow(row)
            self._recent_ret.append(ret)
            self._recent_succ.append(float(succ))
        self.ep_return[done] = 0.0
        self.ep_len[done] = 0

    def recent_stats(self) -> tuple[float, float]:
        """Mean return and success rate of the last 1000 episodes."""
        mean_ret = float(np.mean(self._recent_ret)) if self._recent_ret else float("nan")
        return mean_ret, float(np.mean(self._recent_succ)) if self._recent_succ else 0.0

    def sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()


class GreedyEvaluator:
    """The periodic greedy rollout from the scenario start: the solved streak and the best policy so far."""

    def __init__(self, core: BatchedCore, solved_evals: int, keep_best: bool = False) -> None:
        self.core = core
        self.solved_evals = solved_evals
        self.keep_best = keep_best
        self.best_policy: dict[str, NDArray[np.float32]] | None = None
        """The online network of the last evaluation of the best outcome so far (``LoopState.best_rank``; see
        :meth:`kept_policy`)."""

    def kept_policy(self, agent: Learner, state: LoopState) -> dict[str, NDArray[np.float32]]:
        """The network a run writes as its policy: the final one of a solved run; of an unsolved run, for the
        tasks of one mission (one greedy rollout passes or fails), the last that passed, else the last that at
        least arrived collision-free (a formation out of shape), else the final one. A task evaluated on a
        mission set (the generalist) keeps its final network: its evaluations' success rates differ by noise
        (256 missions: about +-1.1 points), and keeping the last one above the bar would select that noise over
        more training (the first generalist trained this way kept a network 5 M steps older with 2.4% longer
        paths). With ``keep_best``, the network of the shortest solving rollout."""
        if self.keep_best and self.best_policy is not None and state.best_rank == 2:
            return self.best_policy  # the shortest solving rollout's network (``TrainConfig.keep_best``)
        if state.solved or self.best_policy is None or not self.core.needs_scenario:
            return agent.online.state_dict()
        return self.best_policy

    def evaluate(self, agent: Learner, state: LoopState, wall_s: float) -> dict[str, Any]:
        """One greedy rollout; updates the loop state (streak, solved, first solve), appends its entry to
        ``state.evals`` and returns it. The caller schedules the next one."""
        entry: dict[str, Any] = {"env_steps": state.env_steps, "episodes": state.episodes, "wall_s": wall_s}
        if self.core.needs_scenario:  # one mission: the scenario start
            ro = greedy_rollout(self.core, agent)
            ok = self.core.solves(ro.success, ro.path)
            entry.update(success=ro.success, collision=ro.collision, steps=ro.steps)
            entry.update(in_shape=self.core.in_shape_fraction(ro.path), solves=ok)
        else:  # the core's own held-out missions, all at once
            outcome = greedy_missions(self.core, agent)
            ok = outcome["success_rate"] >= self.core.config.solve_rate
            entry.update(success=outcome["success_rate"], collision=outcome["collision_rate"], in_shape=1.0)
            entry.update(steps=outcome["mean_steps"], solves=ok)
        state.evals.append(entry)
        rank = 2 if ok else int(bool(entry["success"]) and self.core.needs_scenario)
        shorter = state.best_steps is None or entry["steps"] < state.best_steps
        if rank and (rank > state.best_rank or (rank == state.best_rank and (shorter or not self.keep_best))):
            self.best_policy, state.best_rank, state.best_steps = agent.online.state_dict(), rank, int(entry["steps"])
        if ok and state.first_solved is None:
            state.first_solved = state.env_steps
        state.streak = state.streak + 1 if ok else 0
        state.solved = bool(self.solved_evals) and state.streak >= self.solved_evals
        return entry


class Reporter:
    """A live line (rich) on a terminal, a plain line every ~10 s otherwise (CI logs), and TensorBoard."""

    @staticmethod
    def check_tensorboard() -> None:
        """Fail before anything is written when the optional dependency is missing."""
        import importlib.util

        if importlib.util.find_spec("tensorboard") is None:
            raise ValueError("TensorBoard logging needs the tensorboard package: pip install 'usvnav[tensorboard]'")

    def __init__(
        self, cfg: TrainConfig, out: Path, enabled: bool, tensorboard: bool, state: LoopState, resume: bool
    ) -> None:
        self.enabled, self.total = enabled, cfg.episodes
        self._last_plain = 0.0
        self._bar: Any = None
        self._tb: Any = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(log_dir=str(out / "tensorboard"))
        if enabled and sys.stderr.isatty():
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
            self._task = self._bar.add_task("train", total=self.total, stats="")
        self._line(state.episodes, "starting" if not resume else f"resumed at episode {state.episodes}")

    def on_eval(self, state: LoopState, entry: dict[str, Any], recent: tuple[float, float], rate: float) -> None:
        mean_ret, succ = recent
        ok = entry["solves"]
        self._line(
            state.episodes,
            f"{rate:,.0f} steps/s  return(1k) {mean_ret:.2f}  "
            f"success(1k) {succ:.0%}  greedy {'ok' if ok else 'x'} ({state.streak})",
        )
        if self._tb is not None:
            scalars = {
                "rollout/return_mean_1k": mean_ret,
                "rollout/success_rate_1k": succ,
                "train/env_steps_per_s": rate,
                "train/episodes": state.episodes,
                "eval/greedy_success": float(entry["success"]),
                "eval/greedy_solves": float(ok),
                "eval/in_shape": entry["in_shape"],
            }
            for k, v in scalars.items():
                if math.isfinite(v):
                    self._tb.add_scalar(k, v, state.env_steps)

    def _line(self, episodes: int, stats: str) -> None:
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
        if self._tb is not None:
            self._tb.close()


class StopSignals:
    """SIGINT and SIGTERM set ``requested`` while the loop runs, so it stops between steps, never mid-write
    (outside the main thread signals cannot be caught and nothing is installed)."""

    def __init__(self) -> None:
        self.requested = 0
        """The signal received (0: none)."""
        self._previous: dict[Any, Any] = {}

    def __enter__(self) -> StopSignals:
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():

            def handler(signum: int, frame: Any) -> None:
                self.requested = signum

            self._previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc: object) -> None:
        import signal

        for sig, h in self._previous.items():
            signal.signal(sig, h)
