"""How far does the formation's safety shield get without any learning? (docs/results/formation_learning_aids.md)

A uniformly random joint action among those the shield allows, from the scenario start, for many formations at
once; reports the fraction that reach the goal area, collide, or are still out at the step limit, and the
fraction that solve the flexible task as training judges it (arrival in shape, re-formed, in range outside the
narrows: :meth:`FormationCore.solves`), with the mean fraction of poses in shape. Usage::

    python benchmarks/shield_random_policy.py                    # dense at 30 px/step, portsmouth at 20
    python benchmarks/shield_random_policy.py --maps simple:30 --episodes 512
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from usvnav.envs.formation import FormationConfig, FormationCore, FormationRewardConfig
from usvnav.maps import load_map

VARIANTS = {
    "no shield": {},
    "3-step shield": {"shield": 3},
    "+ coupled viability, 3 px": {"shield": 3, "viability": 25, "viability_cell": 3.0},
    "+ coupled viability, 1 px": {"shield": 3, "viability": 25, "viability_cell": 1.0},
}


def random_shielded(map_name: str, speed: float, episodes: int, seed: int, **shield: float) -> dict[str, float]:
    grid = load_map(map_name)
    cfg = FormationConfig(mode="flexible", speed=speed, rewards=FormationRewardConfig(progress=0.005), **shield)
    t0 = time.perf_counter()
    core = FormationCore(grid, episodes, cfg, autoreset=False)
    core.reset_envs(np.arange(episodes))  # the first mask also fills the lattice's steps-to-go
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    live = np.ones(episodes, bool)
    success = np.zeros(episodes, bool)
    collision = np.zeros(episodes, bool)
    ended = np.full(episodes, cfg.max_steps)
    poses = [np.stack([core.x, core.y, core.phi], axis=-1)]
    for t in range(cfg.max_steps):
        # argmax of uniform noise over the allowed actions = a uniform choice among them, row by row
        actions = np.argmax(rng.random(core.mask.shape) * core.mask, axis=1)
        out = core.step(actions)
        poses.append(np.stack([core.x, core.y, core.phi], axis=-1))
        ended[live & (out.success | out.collision)] = t + 1
        success |= live & out.success
        collision |= live & out.collision
        live &= ~(out.success | out.collision)
        if not live.any():
            break
    path = np.stack(poses)  # (T + 1, episodes, 3, 3)
    solves = [core.solves(bool(success[k]), path[: ended[k] + 1, k]) for k in range(episodes)]
    in_shape = [core.in_shape_fraction(path[: ended[k] + 1, k]) for k in range(episodes)]
    return {
        "success": success.mean(), "collision": collision.mean(), "out": live.mean(), "build_s": build_s,
        "solves": float(np.mean(solves)), "in_shape": float(np.mean(in_shape)),
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", default="dense:30,portsmouth:20", help="MAP:PX_PER_STEP, comma-separated")
    ap.add_argument("--episodes", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"uniformly random allowed joint actions from the scenario start, {args.episodes} episodes, seed {args.seed}")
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
