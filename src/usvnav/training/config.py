"""The typed configuration of a training run: ``TrainConfig(env=SingleUSVConfig | FormationConfig,
dqn=DQNConfig, loop settings)``, its JSON form (``RUN/config.json``) and how defaults, presets, scenarios and a
user's settings combine into one.

Every value has one default, in the dataclass that owns it; validation happens once, in that dataclass's
``__post_init__``. A *setting* is a leaf field addressed by its name (``speed``, ``lr``, ``progress``): names are
unique across the nested configs of one task, so ``{"speed": 30, "lr": 0.01}`` needs no paths (dotted paths such
as ``env.rewards.progress`` are accepted too). The ``usvnav train`` flags are these settings.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal

from usvnav.envs import ACTION_DIMS, ENV_CONFIGS, EnvConfig, make_core
from usvnav.envs.core import BatchedCore
from usvnav.envs.formation import FormationConfig
from usvnav.envs.generalist import GeneralistConfig
from usvnav.envs.single import SingleUSVConfig
from usvnav.learners.dqn import DQNConfig
from usvnav.learners.sac import SACConfig
from usvnav.maps import DEFAULT_MAP, MapError, OccupancyGrid, load_map
from usvnav.training.presets import paper_preset_for, preset
from usvnav.validate import check_literals, from_mapping, positive_int

MAX_ACTIONS = 27
"""Most actions of any task (the formation's joint action)."""
RASTER_BYTES_PER_CELL = 48
"""Bytes per map cell of the collision raster's tables (padded occupancy and its transpose, summed-area table,
lower bound, nearest-obstacle index, safety flags, ray table)."""


class _TaskDefault:
    """The default of a setting whose value depends on the task and the learner (:func:`task_defaults`)."""

    def __repr__(self) -> str:
        return "TASK_DEFAULT"


TASK_DEFAULT: Any = _TaskDefault()
"""A field default meaning "the task's own": replaced in ``TrainConfig.__post_init__`` by :func:`task_defaults`,
so no built config holds it."""

CONFIG_FORMAT = "usvnav-config-2"
"""``format`` of ``config.json``; files without one are the flat layout of usvnav 0.1 and are migrated."""


@dataclass(frozen=True)
class TrainConfig:
    """A fully resolved training run; written to ``RUN/config.json``.

    Its defaults are usvnav's, the ones ``usvnav train TASK`` uses: the settings whose values depend on the task
    (``env``) and the learner (``algo``) default to :func:`task_defaults` of them, so ``TrainConfig()`` is
    ``usvnav train single``, ``TrainConfig(env=FormationConfig())`` is ``usvnav train formation`` and
    ``TrainConfig(env=GeneralistConfig())`` is ``usvnav train generalist``. The paper's values are presets
    (:mod:`usvnav.training.presets`). For SAC the command line (and :func:`usvnav.train_config`) also turns on the
    task's exploring starts (:func:`learner_env`), a setting of ``env``.
    """

    env: EnvConfig = field(default_factory=SingleUSVConfig)
    """The task: a single USV or a formation, with its speed, rewards, episode length and learning aids."""
    algo: Literal["dqn", "sac"] = "dqn"
    """The learner: "dqn" (the paper's, discrete heading changes) or "sac" (Soft Actor-Critic, a continuous
    heading change per vessel within its turn limit)."""
    dqn: DQNConfig = TASK_DEFAULT
    """DQN hyperparameters (``algo`` "dqn"); by default :class:`DQNConfig`'s with the paper's network for the
    task's speed or shape (Tables 1, 2, 4), and the generalist's dueling network (:data:`GENERALIST_DQN`)."""
    sac: SACConfig = TASK_DEFAULT
    """SAC hyperparameters (``algo`` "sac"); by default :class:`SACConfig`'s, with :data:`SAC_HIDDEN` for SAC."""
    map: str = TASK_DEFAULT
    """Named map or path to a .png/.npy map. The generalist's: "generated"."""
    start: tuple[float, float, float] | None = field(
        default=None, metadata={"metavar": ("X", "Y", "HEADING_DEG"), "map_task": True}
    )
    """The mission's start on the map: x, y (px) and heading (deg, counter-clockwise from east). None: the map's
    own (a named map's, or the ``scenario`` of the map file's sidecar ``NAME.json``)."""
    goal: tuple[float, float] | None = field(default=None, metadata={"metavar": ("X", "Y"), "map_task": True})
    """Centre (px) of the mission's goal area. None: the map's own."""
    goal_area_half: float | None = field(
        default=None, metadata={"flag": "goal-half", "metavar": "PX", "map_task": True}
    )
    """Half-size (px) of the mission's goal area. None: the map's own (20 without one)."""
    preset: str = "usvnav"
    """The preset the values came from ("usvnav" = the defaults here)."""
    episodes: int = TASK_DEFAULT
    """Episode budget; training stops earlier once solved (see ``solved_evals``). By task: 40,000, a formation
    200,000, SAC ten times its step budget, the generalist 10,000,000."""
    seed: int = 0
    """Seed of every random number in the run."""
    num_envs: int = field(default=TASK_DEFAULT, metadata={"flag": "envs"})
    """Vessels (episodes) stepped in lockstep. By task: 32, the generalist 256."""
    updates_per_step: int = TASK_DEFAULT
    """Gradient updates after each vector step. By task: 4 (a replay ratio of 8 at batch 64), SAC 1 of its batch
    of 256, the generalist 2."""
    memory: int = TASK_DEFAULT
    """Replay memory capacity in transitions. By task: 20,000, a formation 100,000, the generalist 1,000,000."""
    epsilon: float = TASK_DEFAULT
    """Exploration rate (fixed, as in the paper). By task: 0.1, the generalist 0.05."""
    learning_starts: int = TASK_DEFAULT
    """Env steps collected before the first gradient update. By task: 1,000, the generalist 20,000."""
    eval_every: int = TASK_DEFAULT
    """Env steps between greedy evaluations from the scenario start. By task: 5,000, the generalist 1,000,000."""
    solved_evals: int = 3
    """Stop once this many consecutive greedy evaluations solve the task (0: use the whole budget)."""
    keep_best: bool = TASK_DEFAULT
    """Train the whole budget (no stop at the solved streak) and keep the network whose greedy rollout solved the
    task in the fewest steps (the shortest route at constant speed); the first solved streak is still reported.
    By learner: off, SAC on."""
    n_step: int = TASK_DEFAULT
    """n-step returns: each transition's target sums n discounted rewards before bootstrapping. By task: 1 (the
    paper), the generalist 3."""
    init_from: str | None = None
    """Start from the policy of another run directory (same network shape), e.g. a flexible formation from a
    fixed-shape one: a curriculum. None: random initialisation."""
    max_env_steps: int | None = field(default=TASK_DEFAULT, metadata={"flag": "steps"})
    """Env-step budget as well as the episode budget (None: episodes only). By task: None, SAC
    :data:`SAC_STEPS`, the generalist 15,000,000."""
    device: str = "cpu"
    """Torch device of the torch learner ("cpu", "cuda", "cuda:1", ...; the numpy learner runs on the CPU)."""
    torch_threads: int = TASK_DEFAULT
    """Threads of torch's CPU kernels in a torch learner's run (the machine's cores, not more; numpy's BLAS runs
    on one thread there, its products being small). By learner: 2, SAC 1 (its population trains two learners at a
    time)."""
    population: int = TASK_DEFAULT
    """Learners trained independently from seeds derived from ``seed`` (member 0 takes ``seed`` itself), in
    ``RUN/members/K``, two at a time on two cores; the run keeps the member whose kept network's greedy rollout
    ranks first: solving the task, then arriving, then fewer steps, then a larger discounted return (1: one
    learner, no ``members`` folder). A task of one mission only (a single USV or a formation). By learner: 1, SAC
    :data:`SAC_POPULATION`."""
    memory_budget_gb: float = field(default=16.0, metadata={"flag": "memory-budget", "metavar": "GB"})
    """Memory (GB) the run may plan to use: the replay memory, the networks, the envs and the maps' tables are
    estimated before anything is allocated, and a run over the budget is refused with the estimate."""

    def __post_init__(self) -> None:
        unset = [f.name for f in fields(self) if getattr(self, f.name) is TASK_DEFAULT]
        if unset:
            defaults = task_defaults(self.env, self.algo)
            for name in unset:
                object.__setattr__(self, name, defaults[name])
        for name in ("episodes", "num_envs", "updates_per_step", "memory", "eval_every", "n_step"):
            positive_int(name, getattr(self, name))
        for name in ("learning_starts", "solved_evals", "seed"):
            positive_int(name, getattr(self, name), minimum=0)
        check_literals(self)
        if self.algo == "sac" and not ACTION_DIMS[self.env.kind]:
            raise ValueError(f"the {self.env.kind} task has no continuous action: use --algo dqn")
        positive_int("torch_threads", self.torch_threads, maximum=1024)
        positive_int("population", self.population, maximum=64)
        if self.population > 1 and not self.env.uses_map:
            raise ValueError(f"population needs a task of one mission; the {self.kind} is evaluated on a mission set")
        gb = self.memory_budget_gb
        if isinstance(gb, bool) or not isinstance(gb, int | float) or not (math.isfinite(gb) and gb > 0):
            raise ValueError(f"memory_budget_gb must be a positive number of GB, got {gb!r}")
        if self.max_env_steps is not None:
            positive_int("max_env_steps", self.max_env_steps)
        eps = self.epsilon
        if isinstance(eps, bool) or not (isinstance(eps, int | float) and 0.0 <= eps <= 1.0):
            raise ValueError(f"epsilon must be a number in [0, 1], got {eps!r}")
        if not isinstance(self.env, tuple(ENV_CONFIGS.values())):
            raise ValueError(f"env must be one of {', '.join(c.__name__ for c in ENV_CONFIGS.values())}")

        def finite(v: Any) -> bool:
            return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

        for name, size in (("start", 3), ("goal", 2)):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, tuple) and len(value) == size and all(map(finite, value))):
                raise ValueError(f"{name} must be {size} finite numbers, got {value!r}")
        half = self.goal_area_half
        if half is not None and not (finite(half) and half > 0):
            raise ValueError(f"goal_area_half must be a positive number of px, got {half!r}")
        if not self.env.uses_map and (self.start, self.goal, self.goal_area_half) != (None, None, None):
            raise ValueError(f"start, goal and goal_area_half are a map's mission; the {self.kind} draws its own")

    @property
    def kind(self) -> str:
        """ "single" or "formation"."""
        return self.env.kind

    @property
    def batch_size(self) -> int:
        """Transitions per gradient update of the run's learner."""
        return self.sac.sac_batch_size if self.algo == "sac" else self.dqn.batch_size

    @property
    def uses_torch(self) -> bool:
        """Whether the learner runs on torch (its threads and ``device`` apply)."""
        return self.algo == "sac" or self.dqn.backend == "torch"

    @property
    def gamma(self) -> float:
        """The run's learner's discount."""
        return self.sac.sac_gamma if self.algo == "sac" else self.dqn.gamma

    @property
    def replay_ratio(self) -> float:
        """Sample-gradients per env step."""
        return self.batch_size * self.updates_per_step / self.num_envs

    @property
    def eval_envs(self) -> int:
        """Episodes of one greedy evaluation: the scenario start for a map's task, many missions otherwise."""
        return self.env.eval_missions if isinstance(self.env, GeneralistConfig) else 1

    def load_grid(self) -> OccupancyGrid:
        """The run's map with its mission: the map's own, changed where ``start``, ``goal`` or
        ``goal_area_half`` say (MapError, naming the flags, when the map has none and they do not give one)."""
        grid = load_map(self.map)
        if (self.start, self.goal, self.goal_area_half) == (None, None, None):
            return grid
        start = None if self.start is None else (self.start[0], self.start[1], math.radians(self.start[2]))
        with_mission = grid.with_mission(start, self.goal, self.goal_area_half)
        if with_mission is None:
            raise MapError(f"map {grid.name!r} has no mission of its own: give both --start and --goal")
        return with_mission

    def memory_estimate(self, map_cells: int) -> dict[str, float]:
        """Bytes the run will allocate, by part (upper bounds of the big arrays): the replay memory, the networks
        (online, target, gradients, optimiser state, a batch's activations), the envs, and the maps' tables
        (``map_cells``: the run's map; the generalist counts its own generated maps and mission pools)."""
        env, obs_dim, n_actions = self.env, self.env.obs_dim, MAX_ACTIONS
        hidden = self.sac.sac_hidden if self.algo == "sac" else self.dqn.hidden
        sizes = [obs_dim, *hidden, n_actions]
        params = sum((a + 1) * b for a, b in zip(sizes, sizes[1:])) * (3 if self.algo == "sac" else 1)
        if isinstance(env, GeneralistConfig):
            maps = env.train_maps + env.ria_maps + env.eval_maps
            map_cells = maps * env.map_size**2
            pools = maps * env.goals_per_map * env.map_size**2 * 8.0  # geodesic field and descent, float32
        else:
            pools = map_cells * 8.0  # geodesic fields of the progress term
        return {
            "replay": (self.memory + self.num_envs * self.n_step) * (2.0 * obs_dim * 4 + 32 + 2 * n_actions),
            "networks": params * 4.0 * 5 + self.batch_size * 4.0 * sum(sizes) * 6,
            "envs": (self.num_envs + self.eval_envs) * (obs_dim * 4.0 * 8 + n_actions * 16 + 256),
            "maps": map_cells * RASTER_BYTES_PER_CELL + pools,
        }

    def check_memory(self, map_cells: int) -> None:
        """ValueError with the estimate when :meth:`memory_estimate` exceeds ``memory_budget_gb``."""
        parts = self.memory_estimate(map_cells)
        total = sum(parts.values())
        if total > self.memory_budget_gb * 1e9:
            detail = ", ".join(f"{k} {v / 1e9:.3g}" for k, v in parts.items())
            raise ValueError(
                f"memory_budget_gb: the run would need about {total / 1e9:.3g} GB ({detail}), over its budget of "
                f"{self.memory_budget_gb:g} GB; shrink it or raise --memory-budget"
            )

    def make_core(self, grid: OccupancyGrid | None, num_envs: int, evaluation: bool = False) -> BatchedCore:
        """The batched core of this run (``evaluation``: scenario start or held-out missions, no auto-reset)."""
        env = self.env
        if evaluation and isinstance(env, SingleUSVConfig | FormationConfig):
            env = replace(env, random_start=False)
        return make_core(env, grid, num_envs, autoreset=not evaluation, evaluation=evaluation)

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return {"format": CONFIG_FORMAT, "kind": self.kind, **d}

    @staticmethod
    def from_json(d: Any) -> TrainConfig:
        """Rebuild from ``config.json`` (either layout); unknown keys or bad values raise ValueError naming them."""
        if not isinstance(d, dict):
            raise ValueError(f"config must be a JSON object, got {type(d).__name__}")
        if "format" in d and d["format"] != CONFIG_FORMAT:
            raise ValueError(f"config.format must be {CONFIG_FORMAT!r}, got {d['format']!r}")
        d = dict(d) if "format" in d else _migrate_flat(d)
        d.pop("format")
        kind = d.pop("kind", None)
        if not isinstance(kind, str) or kind not in ENV_CONFIGS:
            raise ValueError(f"config.kind must be one of {', '.join(map(repr, ENV_CONFIGS))}, got {kind!r}")
        if not isinstance(d.get("env", {}), dict):
            raise ValueError(f"config.env must be a JSON object, got {type(d['env']).__name__}")
        try:
            # The kind chose the task config, so ``env`` goes in built (dacite keeps a value of the union's type).
            raw_env = d.pop("env", {})
            migrate = {"generalist": _migrate_generalist, "formation": _migrate_formation}.get(kind)
            env = from_mapping(ENV_CONFIGS[kind], migrate(raw_env) if migrate else raw_env)
            return from_mapping(TrainConfig, {**d, "env": env})  # type: ignore[no-any-return]
        except ValueError as exc:
            text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(exc))  # one line, whatever the keys
            raise ValueError(f"config: {text}") from None


def _migrate_formation(env: dict[str, Any]) -> dict[str, Any]:
    """A formation's ``env`` as written before the flexible shape had to re-form: such runs stopped training on the
    leader's arrival, which is what their evaluations keep judging ("arrival")."""
    return {"flexible_solve": "arrival", **env}


def _migrate_generalist(env: dict[str, Any]) -> dict[str, Any]:
    """A generalist's ``env`` as written before the shield had a lookahead, a clearance and the sensor fan a
    layout: ``shield`` true / false was the 1-step shield on / off, the rays were spread evenly, and the shield
    kept no margin from land; and before the ria maps (none trained on)."""
    env = dict(env)
    env.setdefault("ria_maps", 0)
    if isinstance(env.get("shield"), bool):
        env["shield"] = int(env["shield"])
        env.setdefault("sensor_fan", "uniform")
    env.setdefault("clearance", 0)
    return env


LEGACY_ENV_KEYS = {
    "single": {"speed": "speed", "max_steps": "max_steps", "random_start": "random_start",
               "safety_half": "safety_half", "rewards": "rewards"},
    "formation": {"speed": "speed", "max_steps": "max_steps", "random_start": "random_start", "mode": "mode",
                  "formation_rewards": "rewards", "min_in_shape": "min_in_shape", "shield": "shield",
                  "viability": "viability", "viability_cell": "viability_cell",
                  "progress_metric": "progress_metric", "observation": "observation"},
}  # fmt: skip
"""Where the flat usvnav 0.1 ``config.json`` kept each task field (old key -> field of the task config)."""
LEGACY_DROPPED = {"epsilon_start": None, "epsilon_decay_steps": 0}
"""Flat keys that no setting replaces; a run that used them (a value other than this) cannot be read."""


def _migrate_flat(d: dict[str, Any]) -> dict[str, Any]:
    """The nested layout of a flat usvnav 0.1 ``config.json`` (task fields gathered under ``env``)."""
    d = dict(d)
    kind = d.pop("kind", "single")
    if not isinstance(kind, str) or kind not in LEGACY_ENV_KEYS:
        raise ValueError(f"config.kind must be 'single' or 'formation', got {kind!r}")
    for key, unused in LEGACY_DROPPED.items():
        if key in d and d.pop(key) not in (unused,):
            raise ValueError(f"config.{key} is no longer supported (a linear epsilon schedule)")
    env = {new: d.pop(old) for old, new in LEGACY_ENV_KEYS[kind].items() if old in d}
    for other in set(LEGACY_ENV_KEYS["single"]) ^ set(LEGACY_ENV_KEYS["formation"]):
        d.pop(other, None)  # the other task's fields: their defaults (0.1 validated them)
    return {**d, "format": CONFIG_FORMAT, "kind": kind, "env": env}


# ------------------------------------------------------------------------------------------- settings
def leaf_fields(cls: type, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field[Any], type]]:
    """``(dotted path, field, owner class)`` of every leaf field of a (nested) config dataclass. A field holding
    a config dataclass is descended into; one holding a union of them (``TrainConfig.env``) is skipped, its
    members being per task (see :func:`setting_paths`)."""
    hints = typing.get_type_hints(cls)
    for f in fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            yield from leaf_fields(tp, f"{prefix}{f.name}.")  # type: ignore[arg-type]
        elif not all(dataclasses.is_dataclass(a) for a in typing.get_args(tp) or [None]):
            yield f"{prefix}{f.name}", f, cls


def setting_paths(kind: str) -> dict[str, str]:
    """Setting name -> dotted path in the :class:`TrainConfig` of a task (names are unique; tested)."""
    out: dict[str, str] = {}
    for path, f, _ in train_leaves(kind):
        if f.name in out:
            raise AssertionError(f"setting {f.name!r} is ambiguous: {out[f.name]} and {path}")  # pragma: no cover
        out[f.name] = path
    return out


def train_leaves(kind: str) -> Iterator[tuple[str, dataclasses.Field[Any], type]]:
    """:func:`leaf_fields` of the :class:`TrainConfig` of a task (its ``env`` config's fields under ``env.``)."""
    yield from leaf_fields(TrainConfig)  # the task union ``env`` is no leaf: its fields follow
    yield from leaf_fields(ENV_CONFIGS[kind], "env.")


def apply_settings(cfg: TrainConfig, settings: Mapping[str, Any]) -> TrainConfig:
    """``cfg`` with the given settings replaced (names or dotted paths; None values are ignored)."""
    paths = setting_paths(cfg.kind)
    nested: dict[str, Any] = {}
    for key, value in settings.items():
        if value is None:
            continue
        path = key if "." in key else paths.get(key)
        if path is None or path.split(".")[-1] not in paths or paths[path.split(".")[-1]] != path:
            raise ValueError(f"unknown setting {key!r} for a {cfg.kind} run")
        nested[path] = value
    return _replace_paths(cfg, nested)


def _replace_paths(obj: Any, values: Mapping[str, Any]) -> Any:
    direct: dict[str, Any] = {}
    deeper: dict[str, dict[str, Any]] = {}
    for path, value in values.items():
        head, _, rest = path.partition(".")
        if rest:
            deeper.setdefault(head, {})[rest] = value
        else:
            direct[head] = tuple(value) if isinstance(value, list) else value
    for head, sub in deeper.items():
        direct[head] = _replace_paths(getattr(obj, head), sub)
    return replace(obj, **direct) if direct else obj


SAC_STEPS: dict[str, int] = {"single": 300_000, "formation": 300_000}
"""SAC's env-step budget by default, per task (per member of a population). Why this budget, measured:
docs/measurements/sac.md, "Why SAC's defaults"."""
SAC_HIDDEN: dict[str, tuple[int, int]] = {"single": (128, 128)}
"""SAC's hidden layers by default where they differ from ``SACConfig.sac_hidden`` (64-64), per task: 128-128 for a
single USV (docs/measurements/sac.md, "Why SAC's defaults")."""
SAC_POPULATION: dict[str, int] = {"single": 8, "formation": 8}
"""SAC's population by default (``population``, :mod:`usvnav.training.population`), per task: eight independent
learners of :data:`SAC_STEPS` each, two at a time on two cores, keeping the best-ranked. One learner takes the
geodesic's homotopy class (or, for the formation, solves in shape) at some rate p; eight miss it with probability
(1 - p)^8 (docs/measurements/sac.md, "Why SAC's defaults")."""
SAC_RANDOM_START_SHARE = 1.0
"""SAC's share of episodes from random water cells by default (``random_start_share``)."""


SAC_TORCH_THREADS = 1
"""SAC's torch threads by default: one, since its default population trains two learners at a time on two cores
(:mod:`usvnav.training.population`); a lone learner (``--population 1``) may take two."""


SAC_FIXED_SHAPE: dict[str, Any] = {"shield": 1, "shape_shield": "rigid", "shape_shield_narrows": True}
"""What keeps a fixed triangle under continuous joint actions: three sampled turns are never equal, so the rigid
shape shield passes on the same turn for all three (their mean, :meth:`usvnav.envs.formation.FormationCore.
shield_turns`) and the triangle translates exactly, with a one-step collision check; the discrete learner keeps
the shape by the paper's action penalty alone."""


GENERALIST_DQN = DQNConfig(
    hidden=(256, 256), lr=3e-4, gamma=0.98, batch_size=256, target_update=2000, double_dqn=True,
    loss="huber", max_grad_norm=10.0, backend="torch", dueling=True, optimizer="adam",
)  # fmt: skip
"""The generalist's learner: a dueling Double DQN over a 256-256 MLP, Adam, Huber loss (torch)."""
GENERALIST_LOOP: dict[str, Any] = {
    "map": "generated", "episodes": 10_000_000, "num_envs": 256, "updates_per_step": 2, "memory": 1_000_000,
    "epsilon": 0.05, "learning_starts": 20_000, "eval_every": 1_000_000, "n_step": 3, "max_env_steps": 15_000_000,
}  # fmt: skip
"""The generalist's loop: 256 vessels in lockstep over 192 generated maps, 3-step returns, a memory of a million
transitions, evaluation every million env steps on 256 held-out missions, 15 million env steps."""
MAP_TASK_LOOP: dict[str, Any] = {
    "map": DEFAULT_MAP, "episodes": 40_000, "num_envs": 32, "updates_per_step": 4, "memory": 20_000,
    "epsilon": 0.1, "learning_starts": 1_000, "eval_every": 5_000, "n_step": 1, "max_env_steps": None,
}  # fmt: skip
"""The loop of the tasks of one map and mission: 32 vessels in lockstep, 4 updates per vector step (a replay
ratio of 8); a formation's 27 joint actions and 9 features take a larger memory and budget (Tables 2, 4)."""


def task_defaults(env: EnvConfig, algo: str = "dqn") -> dict[str, Any]:
    """usvnav's defaults of the settings that depend on the task and the learner (:data:`TASK_DEFAULT`): DQN's
    is :class:`DQNConfig`'s (Double DQN, lr 0.01, the target copied every 500 updates) with the paper's network
    for the task's speed or shape (Tables 1, 2, 4; the generalist :data:`GENERALIST_DQN`). SAC
    (``algo`` "sac") makes one update of its batch of 256 per vector step (the same replay ratio, 8), trains
    :data:`SAC_STEPS` env steps in a population of :data:`SAC_POPULATION`, and keeps the network of the shortest
    greedy route."""
    kind = env.kind
    out: dict[str, Any] = {"keep_best": False, "torch_threads": 2, "population": 1, "sac": SACConfig()}
    if kind == "generalist":
        return {**out, **GENERALIST_LOOP, "dqn": GENERALIST_DQN}
    assert isinstance(env, SingleUSVConfig | FormationConfig)
    mode = env.mode if isinstance(env, FormationConfig) else "flexible"
    hidden = tuple(preset(paper_preset_for(kind, float(env.speed), mode))["dqn"]["hidden"])
    out.update(MAP_TASK_LOOP, dqn=DQNConfig(hidden=hidden))  # type: ignore[arg-type]
    if kind == "formation":
        out.update(memory=100_000, episodes=200_000)
    if algo == "sac":  # exploring starts, the whole budget, and the shortest route seen (docs/results/sac.md)
        steps = SAC_STEPS[kind]
        out.update(
            sac=SACConfig(sac_hidden=SAC_HIDDEN[kind]) if kind in SAC_HIDDEN else SACConfig(),
            updates_per_step=1, keep_best=True, max_env_steps=steps, episodes=10 * steps,
            torch_threads=SAC_TORCH_THREADS, population=SAC_POPULATION.get(kind, 1),
        )  # fmt: skip
    return out


def learner_env(env: EnvConfig, algo: str) -> EnvConfig:
    """The task's env for the learner: SAC learns from exploring starts (every episode from a random water cell
    for a single USV), and a fixed triangle under continuous joint actions keeps its shape by
    :data:`SAC_FIXED_SHAPE`; DQN's env is the task's own."""
    if algo != "sac":
        return env
    if isinstance(env, SingleUSVConfig):
        return replace(env, random_start=True, random_start_share=SAC_RANDOM_START_SHARE)
    if isinstance(env, FormationConfig):
        return replace(env, random_start=True, **(SAC_FIXED_SHAPE if env.mode == "fixed" else {}))
    return env


def usvnav_defaults(kind: str, speed: float, mode: str = "flexible", algo: str = "dqn") -> TrainConfig:
    """usvnav's defaults for a task at ``speed`` (a formation in ``mode``) and learner: ``TrainConfig``'s own,
    with the learner's env (:func:`learner_env`)."""
    if kind not in ("single", "formation"):
        raise ValueError(f"usvnav_defaults is for the tasks of one map (single, formation), not {kind}")
    mode_ = typing.cast(Literal["fixed", "flexible"], mode)
    env: EnvConfig = FormationConfig(speed=speed, mode=mode_) if kind == "formation" else SingleUSVConfig(speed=speed)
    return TrainConfig(env=learner_env(env, algo), algo=algo)  # type: ignore[arg-type]


def resolve_config(kind: str, preset_name: str | None = None, settings: Mapping[str, Any] | None = None) -> TrainConfig:
    """The defaults of the task, then the preset (None or "usvnav": usvnav's defaults), then ``settings``."""
    if kind not in ENV_CONFIGS:
        raise ValueError(f"kind must be one of {', '.join(map(repr, ENV_CONFIGS))}, got {kind!r}")
    given = {k.split(".")[-1]: v for k, v in (settings or {}).items() if v is not None}
    if preset_name and preset_name != "usvnav":
        p = preset(preset_name)
        if p["kind"] != kind:
            raise ValueError(f"preset {preset_name!r} is for {p['kind']}, not {kind}")
        mode = p["env"].get("mode")
        if mode is not None and given.get("mode", mode) != mode:
            raise ValueError(f"preset {preset_name!r} is for the {mode} shape, not {given['mode']}")
        base = TrainConfig(
            env=ENV_CONFIGS[kind](**p["env"]), dqn=DQNConfig(**p["dqn"]), preset=preset_name, **p["loop"]
        )
    elif kind == "generalist":
        base = TrainConfig(env=ENV_CONFIGS["generalist"]())
    else:
        speed = given.get("speed", ENV_CONFIGS[kind]().speed)
        base = usvnav_defaults(kind, float(speed), str(given.get("mode", "flexible")), str(given.get("algo", "dqn")))
    return apply_settings(base, settings or {})
