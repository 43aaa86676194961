"""Decision time of a generalist policy: one batched greedy forward pass for N vessels (and, separately, the
observation with its range fan), per vessel-step, against the fast-marching planner's time per plan.

Usage::

    python benchmarks/generalist_decision_time.py [--policy RUN] [--envs 1024]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

from usvnav.machine import cpu_model
from usvnav.maps import named_map
from usvnav.planners.fmm import fmm_plan
from usvnav.training.runs import load_generalist


def best_time(fn, repeats: int = 20) -> float:  # type: ignore[no-untyped-def]
    fn()
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, default=None, help="generalist run (default: the shipped policy)")
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    agent = load_generalist(args.policy)
    cfg = agent.config
    core = cfg.make_core(None, args.envs, evaluation=True)
    core.reset(seed=0)
    obs = core.observe()
    forward = best_time(lambda: agent.greedy(obs, core.mask))
    observe = best_time(lambda: core.observe())
    grid = named_map("complex")
    plan = best_time(lambda: fmm_plan(grid, grid.scenario), repeats=5)
    n = args.envs
    print(f"N = {n}, torch threads {args.threads}, network {agent.online.sizes}, {cpu_model()}")
    print(f"policy forward (greedy, masked): {forward * 1e3:.2f} ms per batch = {forward / n * 1e6:.2f} us/vessel-step")
    print(f"observation (rays, goal, chart): {observe * 1e3:.2f} ms per batch = {observe / n * 1e6:.2f} us/vessel-step")
    print(f"fast-marching plan on the 500 px complex map: {plan * 1e3:.0f} ms per plan")


if __name__ == "__main__":
    main()
