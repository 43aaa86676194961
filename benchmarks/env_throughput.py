"""Raw single-USV environment throughput: env steps/s with random actions, batched core vs Gymnasium.

Runs, in one process and on one map, the native batched vector env (``vectorization_mode="vector_entry_point"``)
and Gymnasium's ``SyncVectorEnv`` over the single env, for N in {1, 64, 1024, 16384}. Every step includes the exact
route check and the safety test. Usage::

    python benchmarks/env_throughput.py [--map complex] [--speed 30] [--seconds 2]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import usvnav  # noqa: F401
from usvnav.envs import SINGLE_ID
from usvnav.machine import cpu_model


def rate(venv: gym.vector.VectorEnv, n: int, seconds: float, seed: int = 0) -> float:
    venv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, 13, (64, n))
    for i in range(3):  # warm-up
        venv.step(actions[i])
    steps, t0 = 0, time.perf_counter()
    while True:
        for i in range(8):
            venv.step(actions[(steps + i) % 64])
        steps += 8
        dt = time.perf_counter() - t0
        if dt > seconds:
            return steps * n / dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="complex")
    ap.add_argument("--speed", type=float, default=30.0)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--sizes", default="1,64,1024,16384")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"map {args.map}, {args.speed:g} px/step, random actions, auto-reset; env steps per second on {cpu_model()}")
    print("| N | usvnav batched | Gymnasium SyncVectorEnv | ratio |")
    print("|---:|---:|---:|---:|")
    for n in sizes:
        kw = dict(map=args.map, speed=args.speed)
        native = gym.make_vec(SINGLE_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)
        r_native = rate(native, n, args.seconds)
        sync = gym.make_vec(SINGLE_ID, num_envs=n, vectorization_mode="sync", **kw)
        r_sync = rate(sync, n, args.seconds)
        print(f"| {n} | {r_native:,.0f} | {r_sync:,.0f} | {r_native / r_sync:,.1f}x |", flush=True)


if __name__ == "__main__":
    main()
