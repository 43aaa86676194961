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

from usvnav.dqn import DQNConfig
from usvnav.envs import ACTION_DIMS, ENV_CONFIGS, EnvConfig, make_core
from usvnav.envs.core import BatchedCore
from usvnav.envs.formation import FormationConfig
from usvnav.envs.generalist import GeneralistConfig
from usvnav.envs.single import SingleUSVConfig
from usvnav.maps import DEFAULT_MAP, MapError, OccupancyGrid, load_map
from usvnav.presets import paper_preset_for, preset
from usvnav.sac import SACConfig
from usvnav.validate import check_literals, from_mapping, positive_int

MAX_ACTIONS = 27
"""Most actions of any task (the formation's joint action)."""
RASTER_BYTES_PER_CELL = 48
"""Bytes per map cell of the collision raster's tables (padded occupancy and its transpose, summed-area table,
lower bound, nearest-obstacle index, safety flags, ray table)."""

CONFIG_FORMAT = "usvnav-config-2"
"""``format`` of ``config.json``; files without one are the flat layout of usvnav 0.1 and are migrated."""


@dataclass(frozen=True)
class TrainConfig:
    """A fully resolved training run; written to ``RUN/config.json``."""

    env: EnvConfig = field(default_factory=SingleUSVConfig)
    """The task: a single USV or a formation, with its speed, rewards, episode length and learning aids."""
    algo: Literal["dqn", "sac"] = "dqn"
    """The learner: "dqn" (the paper's, discrete heading changes) or "sac" (Soft Actor-Critic, a continuous
    heading change per vessel within its turn limit)."""
    dqn: DQNConfig = field(default_factory=DQNConfig)
    """DQN hyperparameters (``algo`` "dqn")."""
    sac: SACConfig = field(default_factory=SACConfig)
    """SAC hyperparameters (``algo`` "sac")."""
    map: str = DEFAULT_MAP
    """Named map or path to a .png/.npy map."""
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
    episodes: int = 40_000
    """Episode budget; training stops earlier once solved (see ``solved_evals``)."""
    seed: int = 0
    """Seed of every random number in the run."""
    num_envs: int = field(default=32, metadata={"flag": "envs"})
    """Vessels (episodes) stepped in lockstep."""
    updates_per_step: int = 4
    """Gradient updates after each vector step."""
    memory: int = 20_000
    """Replay memory capacity in transitions."""
    epsilon: float = 0.1
    """Exploration rate (fixed, as in the paper)."""
    learning_starts: int = 1_000
    """Env steps collected before the first gradient update."""
    eval_every: int = 5_000
    """Env steps between greedy evaluations from the scenario start."""
    solved_evals: int = 3
    """Stop once this many consecutive greedy evaluations solve the task (0: use the whole budget)."""
    keep_best: bool = False
    """Train the whole budget (no stop at the solved streak) and keep the network whose greedy rollout solved the
    task in the fewest steps (the shortest route at constant speed); the first solved streak is still reported."""
    n_step: int = 1
    """n-step returns: each transition's target sums n discounted rewards before bootstrapping (1: the paper)."""
    init_from: str | None = None
    """Start from the policy of another run directory (same network shape), e.g. a flexible formation from a
    fixed-shape one: a curriculum. None: random initialisation."""
    max_env_steps: int | None = field(default=None, metadata={"flag": "steps"})
    """Env-step budget as well as the episode budget (None: episodes only)."""
    device: str = "cpu"
    """Torch device of the torch learner ("cpu", "cuda", "cuda:1", ...; the numpy learner runs on the CPU)."""
    torch_threads: int = 2
    """Threads of torch's CPU kernels in a torch learner's run (the machine's cores, not more; numpy's BLAS runs
    on one thread there, its products being small)."""
    population: int = 1
    """Learners trained independently from seeds derived from ``seed`` (member 0 takes ``seed`` itself), in
    ``RUN/members/K``, two at a time on two cores; the run keeps the member whose kept network's greedy rollout
    ranks first: solving the task, then arriving, then fewer steps, then a larger discounted return (1: one
    learner, no ``members`` folder). A task of one mission only (a single USV or a formation)."""
    memory_budget_gb: float = field(default=16.0, metadata={"flag": "memory-budget", "metavar": "GB"})
    """Memory (GB) the run may plan to use: the replay memory, the networks, the envs and the maps' tables are
    estimated before anything is allocated, and a run over the budget is refused with the estimate."""

    def __post_init__(self) -> None:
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
        return int(getattr(self.env, "eval_missions", 1))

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
"""SAC's env-step budget by default, per task (per member of a population): about 40-50 s for a single USV and
80-160 s for a formation, one core each. A single learner needed 600,000 (at 300,000 two of three Fig. 10(c) seeds
never had a greedy rollout that arrived); in a population of eight a member that does not arrive costs nothing, and
the routes within 1.15 x the geodesic appeared by 245,000 steps in every member of seeds 0-2 that found one
(docs/results/sac.md). On the formation 1,000,000 left Fig. 14(c) seed 0 colliding as at 300,000
(docs/results/sac_formation.md)."""
SAC_HIDDEN: dict[str, tuple[int, int]] = {"single": (128, 128)}
"""SAC's hidden layers by default where they differ from ``SACConfig.sac_hidden`` (64-64), per task: 128-128 for a
single USV. Which route a run ends with is close to a coin flip between going through the gaps and around the
obstacles; over the runs recorded in docs/results/sac.md, 128-128 took a route within 1.15 x the geodesic on half
of the Fig. 10(b) and 10(c) runs (64-64: 1 of 9, 2 of 7) and a third of 10(d)'s (64-64: 4 of 6)."""
SAC_POPULATION: dict[str, int] = {"single": 8, "formation": 8}
"""SAC's population by default (``population``, :mod:`usvnav.population`), per task: eight independent learners
of :data:`SAC_STEPS` each for a single USV, two at a time on two cores, keeping the best-ranked. One learner takes
the geodesic's homotopy class at rate p (within 1.15 x the geodesic at 300,000 steps, 24 members of seeds 0-2 each:
Fig. 10(b) 4, 10(c) 8, 10(d) 12, docs/results/sac.md); eight miss it with probability (1 - p)^8, about 0.23, 0.04
and 0.004; four of 600,000 steps, in about the same time, 0.48, 0.20 and 0.06 if p is no higher at 600,000 (the
routes found appeared early). The formation too, eight: with the viability lattice behind its shield (the SAC
scenarios', :data:`usvnav.experiments.scenarios.SAC_FORMATION_AIDS`) one learner solves Fig. 14(c) in shape about
once in three (7 of the 24 members of seeds 0-2; the others split round the obstacles and arrive out of shape), so
eight miss on a seed with probability about 0.06; Fig. 12(a)-14(b): 24 of 24 each (docs/results/sac_formation.md)."""
SAC_RANDOM_START_SHARE = 1.0
"""SAC's share of episodes from random water cells by default (``random_start_share``; 0.5 measured no better on
Fig. 10(b), worse on 10(c), docs/results/sac.md)."""


SAC_TORCH_THREADS = 1
"""SAC's torch threads by default: one, since its default population trains two learners at a time on two cores
(:mod:`usvnav.population`). A lone learner (``--population 1``) may take two: 30,000-step Fig. 10(a) runs,
128-128, alone on the 2-core machine, measured 7,569-9,093 env steps/s at one thread and 8,657-11,016 at two,
about 1.2 x (before numpy's BLAS was held to one thread in torch runs its idle workers, spinning on torch's
cores, made two threads 3-5 x slower: 1,873 env steps/s)."""


SAC_FIXED_SHAPE: dict[str, Any] = {"shield": 1, "shape_shield": "rigid", "shape_shield_narrows": True}
"""What keeps a fixed triangle under continuous joint actions: three sampled turns are never equal, so the rigid
shape shield passes on the same turn for all three (their mean, :meth:`usvnav.envs.formation.FormationCore.
shield_turns`) and the triangle translates exactly, with a one-step collision check; the discrete learner keeps
the shape by the paper's action penalty alone."""


def usvnav_defaults(kind: str, speed: float, mode: str = "flexible", algo: str = "dqn") -> TrainConfig:
    """usvnav's defaults for a task: the paper's network for this speed (Tables 1, 2, 4), gamma, epsilon, batch
    and memory, with 32 vessels in lockstep, 4 updates per vector step (replay ratio 8), lr 0.01, the target
    copied every 500 updates and the Double DQN target (``benchmarks/scenarios.py`` measures the effect). SAC
    (``algo`` "sac") makes one update of its batch of 256 per vector step (the same replay ratio, 8), trains from
    exploring starts for :data:`SAC_STEPS` env steps, and keeps the network of the shortest greedy route (the
    fixed formation with :data:`SAC_FIXED_SHAPE`)."""
    dqn = DQNConfig(**{**preset(paper_preset_for(kind, speed, mode))["dqn"], "lr": 1e-2, "double_dqn": True})
    base = TrainConfig(env=ENV_CONFIGS[kind](), dqn=replace(dqn, target_update=500))
    if kind == "formation":  # 27 joint actions and 9 features: a larger memory and budget (Tables 2, 4)
        base = replace(base, memory=100_000, episodes=200_000)
    if algo == "sac":  # exploring starts, the whole budget, and the shortest route seen (docs/results/sac.md)
        env = base.env
        if isinstance(env, SingleUSVConfig):
            env = replace(env, random_start=True, random_start_share=SAC_RANDOM_START_SHARE)
        elif isinstance(env, FormationConfig):
            env = replace(env, random_start=True, **(SAC_FIXED_SHAPE if mode == "fixed" else {}))
        steps = SAC_STEPS[kind]
        sac = replace(base.sac, sac_hidden=SAC_HIDDEN[kind]) if kind in SAC_HIDDEN else base.sac
        base = replace(base, algo="sac", env=env, sac=sac, updates_per_step=1, keep_best=True, max_env_steps=steps,
                       episodes=10 * steps, torch_threads=SAC_TORCH_THREADS,
                       population=SAC_POPULATION.get(kind, 1))  # fmt: skip
    return base


GENERALIST_DQN = DQNConfig(
    hidden=(256, 256), lr=3e-4, gamma=0.98, batch_size=256, target_update=2000, double_dqn=True,
    loss="huber", max_grad_norm=10.0, backend="torch", dueling=True, optimizer="adam",
)  # fmt: skip
"""The generalist's learner: a dueling Double DQN over a 256-256 MLP, Adam, Huber loss (torch)."""


def generalist_defaults() -> TrainConfig:
    """The generalist's defaults: 256 vessels in lockstep over 192 generated maps, 3-step returns, a memory of
    a million transitions, evaluation every million env steps on 256 held-out missions, 15 million env steps
    (about 16 minutes on 2 cores)."""
    return TrainConfig(
        env=ENV_CONFIGS["generalist"](), dqn=GENERALIST_DQN, map="generated", episodes=10_000_000,
        num_envs=256, updates_per_step=2, memory=1_000_000, epsilon=0.05, learning_starts=20_000,
        eval_every=1_000_000, solved_evals=3, n_step=3, max_env_steps=15_000_000,
    )  # fmt: skip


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
        base = generalist_defaults()
    else:
        speed = given.get("speed", ENV_CONFIGS[kind]().speed)
        base = usvnav_defaults(kind, float(speed), str(given.get("mode", "flexible")), str(given.get("algo", "dqn")))
    return apply_settings(base, settings or {})
