"""The experiment commands over :mod:`usvnav.experiments`: ``usvnav bench`` (a fixed-seed mission suite),
``usvnav sweep`` (scenarios x settings x seeds on Ray) and ``usvnav reproduce`` (the paper's report)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from usvnav.cli.common import CURRENT_SPECS, SUMMARIES, CliError, bounded_int, non_negative_float, positive_float, seed


def add_bench_parser(sub: Any) -> None:
    from usvnav.experiments.bench import CALM_METHODS, METHODS, SEA_METHODS

    bn = sub.add_parser("bench", help=SUMMARIES["bench"])
    bn.add_argument(
        "suite", choices=["generated", "paper", "harbours"], help="mission set: generated maps, the paper's, harbours"
    )
    bn.add_argument(
        "--n", type=bounded_int(1, 100_000, "a number of missions"), default=200, help="missions (default 200)"
    )
    bn.add_argument("--methods", help=f"comma-separated: {', '.join(METHODS)} (default {','.join(CALM_METHODS)}; in a "
                    f"current {','.join(SEA_METHODS)})")  # fmt: skip
    bn.add_argument(
        "--policy", type=Path, metavar="RUN", help="generalist run directory (rl; default: the shipped one)"
    )
    bn.add_argument("--maps", nargs="*", default=None, help="more harbour maps (names or files) for 'harbours'")
    bn.add_argument("--seed", type=seed, default=0, help="seed of the mission set (default 0)")
    bn.add_argument("--out", type=Path, required=True, help="folder for results.json and RESULTS.md")
    bn.add_argument("--current", metavar="SPEC", help=f"sail every plan in this current ({CURRENT_SPECS}), judged "
                    "against time-optimal")  # fmt: skip
    bn.add_argument("--wind", metavar="SPEED,DIR", help="with it this wind (m/s, degrees it blows from): leeway")
    bn.add_argument("--vessel", choices=["paper", "otter"], default="otter",
                    help="the vessel model in a current (default otter)")  # fmt: skip
    bn.add_argument("--clearance-m", type=non_negative_float, metavar="M", help="every method keeps this margin "
                    "from land (m; px on maps without a scale), each arrival checked (default none)")  # fmt: skip


def run_bench(args: argparse.Namespace) -> int:
    from usvnav.experiments.bench import CALM_METHODS, METHODS, SEA_METHODS, Sea, bench

    sea = Sea(args.current, args.wind, args.vessel)
    default = SEA_METHODS if sea.active else CALM_METHODS
    methods = [m.strip() for m in (args.methods or ",".join(default)).split(",") if m.strip()]
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        raise CliError(f"unknown method(s) {unknown}; known: {', '.join(METHODS)}")
    if args.clearance_m and sea.active:
        raise CliError("--clearance-m with --current is not built yet: a margin bench is in calm water")
    summary = bench(args.suite, args.n, methods, args.policy, args.out, args.seed, args.maps, sea=sea,
                    clearance_m=args.clearance_m)  # fmt: skip
    print((args.out / "RESULTS.md").read_text().rstrip())
    return 0 if summary else 1


def add_sweep_parser(sub: Any) -> None:
    sw = sub.add_parser("sweep", help=SUMMARIES["sweep"])
    sw.add_argument("--config", type=Path, metavar="TOML", help="a sweep file (its keys as the flags; flags win)")
    sw.add_argument("--out", type=Path, help="sweep folder (re-run it to finish an interrupted sweep)")
    sw.add_argument("--scenarios", help="comma-separated paper scenarios (default fig10a,fig10b,fig10c,fig10d)")
    sw.add_argument("--seeds", help="seeds: 0-9, 0,3,7 or 0-2,10 (default 0-9)")
    sw.add_argument("--set", action="append", metavar="KEY=V1,V2", help="sweep a setting over values (repeatable)")
    sw.add_argument(
        "--episodes", type=bounded_int(1, 100_000_000, "a number of episodes"), help="episode budget of every trial"
    )
    sw.add_argument("--address", help="a running Ray cluster: auto or HOST:PORT (default: a local Ray for the sweep)")
    sw.add_argument("--cpus-per-trial", type=bounded_int(1, 1024, "a number of CPUs"), help="CPUs per trial (1)")
    sw.add_argument("--retries", type=bounded_int(0, 100, "a number of retries"), help="reruns of a dead worker (3)")
    sw.add_argument(
        "--checkpoint-every",
        type=positive_float,
        metavar="SECONDS",
        help="checkpoint interval of every trial: what a retried trial loses at most (default 60)",
    )
    sw.add_argument("--quiet", action="store_true", help="no progress display")


SWEEP_KEYS = ("scenarios", "seeds", "episodes", "cpus_per_trial", "retries", "checkpoint_every")
"""The sweep options a ``--config`` file may also set (the flag wins)."""


def run_sweep(args: argparse.Namespace) -> int:
    from usvnav.experiments.sweep import SweepConfig, merge_settings, read_sweep_file, sweep

    spec = read_sweep_file(args.config) if args.config else {}
    out = args.out or (Path(spec.pop("out")) if isinstance(spec.get("out"), str) else None)
    address = args.address or spec.pop("address", None)
    spec.pop("out", None)
    if out is None:
        raise CliError('--out SWEEP is required (or out = "..." in the --config file)')
    spec.update({key: vars(args)[key] for key in SWEEP_KEYS if vars(args)[key] is not None})
    if args.set:
        spec["set"] = merge_settings(spec.get("set", {}), args.set)
    config = SweepConfig.from_mapping(spec, f"--config {args.config}" if args.config else "sweep")
    try:
        rows = sweep(config, out, address, progress=not args.quiet)
    except ConnectionError as exc:
        raise CliError(f"--address {address}: cannot reach a Ray cluster ({exc})") from None
    print((out / "summary.md").read_text().rstrip())
    print(f"{len(rows)} trials: {out}/results.csv, {out}/summary.md, {out}/profiles.png")
    return 0


def add_reproduce_parser(sub: Any) -> None:
    rp = sub.add_parser("reproduce", help=SUMMARIES["reproduce"])
    budget = rp.add_mutually_exclusive_group()
    budget.add_argument("--quick", action="store_true", help="capped budgets, about 10-12 minutes on 2 cores (default)")
    budget.add_argument("--full", action="store_true", help="the paper's episode budgets")
    rp.add_argument("--out", type=Path, required=True, help="report folder (an interrupted report resumes)")
    seeds = rp.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=seed, default=0, help="training seed of every scenario (default 0)")
    seeds.add_argument(
        "--seeds",
        type=bounded_int(2, 1000, "a number of seeds"),
        metavar="N",
        help="every scenario on seeds 0..N-1, trained as a Ray sweep, each clause counted over them",
    )
    rp.add_argument("--address", help="with --seeds: a running Ray cluster (auto or HOST:PORT)")


def run_reproduce(args: argparse.Namespace) -> int:
    from usvnav.experiments.reproduce import reproduce, reproduce_over_seeds

    def log(msg: str) -> None:
        print(f"[reproduce] {msg}", flush=True)

    if args.seeds:
        report = reproduce_over_seeds(args.out, args.seeds, full=args.full, address=args.address, log=log)
    elif args.address:
        raise CliError("--address needs --seeds N (one seed trains in this process)")
    else:
        report = reproduce(args.out, full=args.full, seed=args.seed, log=log)
    print(f"wrote {report}")
    return 0
