"""Throughput of the generalist's environment: vessel-steps/s at N vessels spread over M generated maps, with the
exact range-sensor fan in every observation and random actions (so episodes end, and restart with new missions,
often: the expensive case). ``--actions allowed`` draws them among the actions the shield allows (what a random
mask-aware policy does: the vessel then lives near land longer, where the shield looks ahead); ``any`` ignores
the mask (vessels crash within a few steps and restart).

Usage::

    python benchmarks/generalist_env_throughput.py [--envs 1024] [--maps 64] [--rays 24] [--no-chart] [--shield K]
        [--actions allowed|any]
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from usvnav.envs.generalist import GeneralistConfig, GeneralistCore
from usvnav.maps.procedural import generated_map


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--maps", type=int, default=64)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--rays", type=int, default=24)
    ap.add_argument("--chart", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--shield", type=int, default=GeneralistConfig.shield, help="shield lookahead (steps; 0: off)")
    ap.add_argument("--actions", choices=("allowed", "any"), default="allowed")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2, help="numba threads of the ray caster")
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    t0 = time.perf_counter()
    maps = [generated_map(seed, size=args.size) for seed in range(args.maps)]
    t1 = time.perf_counter()
    cfg = GeneralistConfig(n_rays=args.rays, chart=args.chart, shield=args.shield, goals_per_map=4)
    core = GeneralistCore(maps, args.envs, cfg)
    t2 = time.perf_counter()
    core.reset(seed=0)
    rng = np.random.default_rng(0)
    u = rng.random((args.steps, args.envs, core.n_actions))

    def draw(k: int) -> np.ndarray:  # uniform among the allowed actions (or all): argmax of masked noise
        return np.argmax(np.where(core.mask, u[k], -1.0) if args.actions == "allowed" else u[k], axis=1)

    core.step(draw(0))  # compile and warm up
    rates, ended = [], 0
    for _ in range(args.repeats):
        t = time.perf_counter()
        for k in range(args.steps):
            out = core.step(draw(k))
            ended += int((out.terminated | out.truncated).sum())
        rates.append(args.steps * args.envs / (time.perf_counter() - t))
    print(
        f"{args.maps} maps of {args.size} px generated in {t1 - t0:.1f} s; atlas + mission pool "
        f"({core.pool.size} goals) in {t2 - t1:.1f} s; N = {args.envs}, {args.rays} rays, chart {args.chart}, "
        f"shield {args.shield}, "
        f"{args.actions} random actions, {args.threads} ray threads"
    )
    per_step = ended / (args.repeats * args.steps)
    print(
        f"vessel-steps/s over {args.repeats} x {args.steps} steps: best {max(rates):,.0f}, median "
        f"{float(np.median(rates)):,.0f}, worst {min(rates):,.0f}; episodes ended per step {per_step:.0f}"
    )


if __name__ == "__main__":
    main()
