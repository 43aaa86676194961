"""How far does the formation's safety shield get without any learning? (docs/results/formation_learning_aids.md)

A uniformly random joint action among those the shield allows, from the scenario start, for many formations at
once; reports the fraction that reach the goal area, collide, or are still out at the step limit, and the
fraction that solve the flexible task as training judges it (arrival in shape, re-formed, in range outside the
narrows: :meth:`FormationCore.solves`), with the mean fraction of poses in shape. Usage::

    python benchmarks/shield_random_policy.py                    # dense at 30 px/step, portsmouth at 20
    python benchmarks/shield_random_policy.py --maps simple:30 --episodes 512
    python benchmarks/shield_random_policy.py --scenarios fig14a,fig14b,fig14c,fig14d,fig16,fig17b   # own aids
    python benchmarks/shield_random_policy.py --scenarios fig14b,fig14c --algo sac   # SAC's aids, continuous

``--algo sac``: each scenario under SAC's aids (``scenario_config(name, algo="sac")``), and the random policy is
continuous, as SAC acts: each vessel's turn uniform in its limit, passed through the continuous shield
(``FormationCore.shield_turns``, via ``step_continuous``).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from usvnav.envs.formation import FormationConfig, FormationCore, FormationRewardConfig
from usvnav.experiments.scenarios import scenario_config
from usvnav.machine import cpu_model
from usvnav.maps import load_map

VARIANTS = {
    "no shield": {},
    "3-step shield": {"shield": 3},
    "+ coupled viability, 3 px": {"shield": 3, "viability": 25, "viability_cell": 3.0},
    "+ coupled viability, 1 px": {"shield": 3, "viability": 25, "viability_cell": 1.0},
    "3-step shield, rigid shape, 3 px margin": {"shield": 3, "shape_shield": "rigid", "shield_margin": 3},
    "rigid shape, 3 px margin, coupled viability": {
        "shield": 3,
        "shape_shield": "rigid",
        "shield_margin": 3,
        "viability": 25,
    },
}


def random_shielded(map_name: str, speed: float, episodes: int, seed: int, **shield: Any) -> dict[str, float]:
    """A random policy under the shield ``shield`` (FormationConfig settings) on a map at a speed."""
    cfg = FormationConfig(mode="flexible", speed=speed, rewards=FormationRewardConfig(progress=0.005), **shield)
    return random_rollouts(FormationCore, load_map(map_name), cfg, episodes, seed)


def random_scenario(name: str, episodes: int, seed: int, algo: str = "dqn") -> dict[str, float]:
    """A random policy under a named scenario's own aids (its shield, shape shield, margin, lattice) for the
    learner ``algo`` ("sac": uniform continuous turns through the continuous shield)."""
    cfg = scenario_config(name, algo=algo)
    core = cfg.make_core(cfg.load_grid(), episodes, evaluation=True)
    assert isinstance(core, FormationCore)
    return random_rollouts(lambda *_args, **_kw: core, None, None, episodes, seed, continuous=algo == "sac")


def random_rollouts(
    make: Any, grid: Any, cfg: Any, episodes: int, seed: int, continuous: bool = False
) -> dict[str, float]:
    """Uniformly random allowed joint actions from the scenario start (``continuous``: uniform turns in the
    limits, which the continuous shield passes or replaces); every criterion of the flexible shape."""
    t0 = time.perf_counter()
    core = make(grid, episodes, cfg, autoreset=False)
    core.reset_envs(np.arange(episodes))  # the first mask also fills the lattice's steps-to-go
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    live = np.ones(episodes, bool)
    success = np.zeros(episodes, bool)
    collision = np.zeros(episodes, bool)
    ended = np.full(episodes, core.config.max_steps)
    poses = [np.stack([core.x, core.y, core.phi], axis=-1)]
    for t in range(core.config.max_steps):
        if continuous:
            out = core.step_continuous(rng.uniform(-1.0, 1.0, (episodes, core.action_dim)))
        else:
            # argmax of uniform noise over the allowed actions = a uniform choice among them, row by row
            out = core.step(np.argmax(rng.random(core.mask.shape) * core.mask, axis=1))
        poses.append(np.stack([core.x, core.y, core.phi], axis=-1))
        ended[live & (out.success | out.collision)] = t + 1
        success |= live & out.success
        collision |= live & out.collision
        live &= ~(out.success | out.collision)
        if not live.any():
            break
    path = np.stack(poses)  # (T + 1, episodes, 3, 3)
    paths = [path[: ended[k] + 1, k] for k in range(episodes)]
    solves = [core.solves(bool(success[k]), paths[k]) for k in range(episodes)]
    reports = [core.shape_report(p) for p in paths]
    arrived = np.flatnonzero(success)
    outside = [r["fraction_in_shape_outside_narrows"] for r in reports]
    return {
        "success": success.mean(), "collision": collision.mean(), "out": live.mean(), "build_s": build_s,
        "solves": float(np.mean(solves)), "in_shape": float(np.mean([core.in_shape_fraction(p) for p in paths])),
        "arrives_in_shape": float(np.mean([success[k] and reports[k]["arrives_in_shape"] for k in range(episodes)])),
        "outside_80": float(np.mean([o is None or o >= 0.8 for o in outside])),
        "re_formed": float(np.mean([r["re_formed"] for r in reports])),
        "keeps_together": float(np.mean([r["keeps_together"] for r in reports])),
        "arrived_clearance_3": float(
            np.mean([min(core.raster.path_clearance(paths[k][:, v, :2]) for v in range(3)) >= 3 for k in arrived])
        ) if arrived.size else 0.0,
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", default="dense:30,portsmouth:20", help="MAP:PX_PER_STEP, comma-separated")
    ap.add_argument(
        "--scenarios", default="", help="named scenarios (e.g. fig14a,fig16): each under its own aids, not --maps"
    )
    ap.add_argument("--algo", choices=("dqn", "sac"), default="dqn", help="with --scenarios: whose aids and actions")
    ap.add_argument("--episodes", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    what = "continuous turns through SAC's shield" if args.algo == "sac" else "allowed joint actions"
    print(f"uniformly random {what} from the scenario start, {args.episodes} episodes, seed {args.seed}, {cpu_model()}")
    if args.scenarios:
        print(
            "| scenario | arrives collision-free | arrives in shape | in shape >= 80% outside narrows | re-forms "
            "(every deformation, and arrives in shape) | no pair > 2 x D3 max | arrivals with >= 3 px clearance "
            "| solves | poses in shape |"
        )
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for name in args.scenarios.split(","):
            r = random_scenario(name, args.episodes, args.seed, args.algo)
            print(
                f"| {name} | {r['success']:.1%} | {r['arrives_in_shape']:.1%} | {r['outside_80']:.1%} "
                f"| {r['re_formed']:.1%} | {r['keeps_together']:.1%} | {r['arrived_clearance_3']:.1%} "
                f"| {r['solves']:.1%} | {r['in_shape']:.1%} |",
                flush=True,
            )
        return
    print("| map | px/step | shield | success | collision | still out | solves (re-forms) | poses in shape | setup s |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for item in args.maps.split(","):
        name, speed = item.split(":")
        for label, shield in VARIANTS.items():
            r = random_shielded(name, float(speed), args.episodes, args.seed, **shield)
            print(
                f"| {name} | {speed} | {label} | {r['success']:.1%} | {r['collision']:.1%} | {r['out']:.1%} "
                f"| {r['solves']:.1%} | {r['in_shape']:.1%} | {r['build_s']:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
