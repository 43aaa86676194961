"""Throughput of the generalist's environment: vessel-steps/s at N vessels spread over M generated maps, with the
exact range-sensor fan in every observation and random actions (so episodes end, and restart with new missions,
often: the expensive case). ``--actions allowed`` draws them among the actions the shield allows (what a random
mask-aware policy does: the vessel then lives near land longer, where the shield looks ahead); ``any`` ignores
the mask (vessels crash within a few steps and restart).

Several shield lookaheads (``--shield 2,0``: the default 2-step shield, and no shield as the baseline) are stepped
in the same process, their repeats interleaved, so the machine's drift (this VM's speed varies by about 25% over
an hour) falls on all of them alike; each is reported with its ratio to the last one.

Usage::

    python benchmarks/generalist_env_throughput.py [--envs 1024] [--maps 64] [--rays 24] [--no-chart]
        [--shield 2,0] [--actions allowed|any]
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from usvnav.envs.generalist import GeneralistConfig, GeneralistCore
from usvnav.machine import cpu_model
from usvnav.maps.procedural import generated_map


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--maps", type=int, default=64)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--rays", type=int, default=24)
    ap.add_argument("--chart", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--shield", default=f"{GeneralistConfig.shield},0", help="shield lookaheads to compare (0: off)")
    ap.add_argument("--actions", choices=("allowed", "any"), default="allowed")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2, help="numba threads of the ray caster")
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    t0 = time.perf_counter()
    maps = [generated_map(seed, size=args.size) for seed in range(args.maps)]
    t1 = time.perf_counter()
    shields = [int(k) for k in args.shield.split(",")]
    cores = {}
    for k in shields:
        cfg = GeneralistConfig(n_rays=args.rays, chart=args.chart, shield=k, goals_per_map=4)
        cores[k] = GeneralistCore(maps, args.envs, cfg)
        cores[k].reset(seed=0)
    t2 = time.perf_counter()
    u = np.random.default_rng(0).random((args.steps, args.envs, cores[shields[0]].n_actions))

    def draw(core: GeneralistCore, k: int) -> np.ndarray:  # uniform among the allowed actions (or all)
        return np.argmax(np.where(core.mask, u[k], -1.0) if args.actions == "allowed" else u[k], axis=1)

    rates: dict[int, list[float]] = {k: [] for k in shields}
    ended = dict.fromkeys(shields, 0)
    for core in cores.values():
        core.step(draw(core, 0))  # compile and warm up
    for _ in range(args.repeats):
        for k, core in cores.items():
            t = time.perf_counter()
            for step in range(args.steps):
                out = core.step(draw(core, step))
                ended[k] += int((out.terminated | out.truncated).sum())
            rates[k].append(args.steps * args.envs / (time.perf_counter() - t))
    print(
        f"{args.maps} maps of {args.size} px generated in {t1 - t0:.1f} s; atlas + mission pool in "
        f"{(t2 - t1) / len(shields):.1f} s per core; N = {args.envs}, {args.rays} rays, chart {args.chart}, "
        f"{args.actions} random actions, {args.threads} ray threads, {cpu_model()}"
    )
    base = np.array(rates[shields[-1]])
    for k in shields:
        r = np.array(rates[k])
        print(
            f"shield {k}: vessel-steps/s over {args.repeats} x {args.steps} steps: best {r.max():,.0f}, median "
            f"{float(np.median(r)):,.0f}, worst {r.min():,.0f}; {float(np.median(r / base)):.2f} x shield "
            f"{shields[-1]}; episodes ended per step {ended[k] / (args.repeats * args.steps):.0f}"
        )


if __name__ == "__main__":
    main()
