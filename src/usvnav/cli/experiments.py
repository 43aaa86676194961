"""The experiment commands over :mod:`usvnav.experiments`: ``usvnav bench`` (a fixed-seed mission suite),
``usvnav sweep`` (scenarios x settings x seeds on Ray) and ``usvnav reproduce`` (the paper's report)."""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from usvnav.cli.common import CURRENT_SPECS, SUMMARIES, CliError, bounded_int, non_negative_float, positive_float, seed


def add_bench_parser(sub: Any) -> None:
    from usvnav.experiments.bench import CALM_METHODS, METHODS, SEA_METHODS

    bn = sub.add_parser("bench", help=SUMMARIES["bench"])
    bn.add_argument(
        "suite",
        choices=["generated", "paper", "harbours", "imazu", "traffic"],
        help="mission set: generated maps, the paper's, harbours; with other vessels: the 22 Imazu encounter "
        "situations (imazu) or harbour missions shared with 2-8 targets crossing the own route (traffic)",
    )
    bn.add_argument(
        "--n", type=bounded_int(1, 100_000, "a number of missions"), default=200, help="missions (default 200)"
    )
    bn.add_argument("--methods", help=f"comma-separated: {', '.join(METHODS)} (default {','.join(CALM_METHODS)}; in a "
                    f"current {','.join(SEA_METHODS)})")  # fmt: skip
    bn.add_argument(
        "--policy", type=Path, metavar="RUN", help="generalist run directory (rl; default: the shipped one)"
    )
    bn.add_argument("--maps", nargs="*", default=None, help="more harbour maps (names or files) for 'harbours' "
                    "(the other suites run fixed maps and refuse it)")  # fmt: skip
    bn.add_argument("--seed", type=seed, default=0, help="seed of the mission set (default 0)")
    bn.add_argument("--out", type=Path, required=True, help="folder for results.json, RESULTS.md and bench.png "
                    "(checked before the bench runs)")  # fmt: skip
    bn.add_argument("--current", metavar="SPEC", help=f"sail every plan in this current ({CURRENT_SPECS}), judged "
                    "against time-optimal")  # fmt: skip
    bn.add_argument("--wind", metavar="SPEED,DIR", help="with it this wind (m/s, degrees it blows from): leeway")
    bn.add_argument("--vessel", choices=["paper", "otter"], default="otter",
                    help="the vessel model in a current (default otter)")  # fmt: skip
    bn.add_argument("--clearance-m", type=non_negative_float, metavar="M", help="every method keeps this margin "
                    "from land (m; px on maps without a scale), each arrival checked (default none)")  # fmt: skip
    imazu = bn.add_argument_group("imazu", "the Imazu situations (methods rl, vo; --n does not apply: there are 22)")
    imazu.add_argument("--speed-mps", type=positive_float, metavar="MPS", help="imazu: the own ship's speed "
                       "(default 5; the targets the same, an overtaken one half)")  # fmt: skip
    imazu.add_argument("--tcpa-s", type=positive_float, metavar="S", help="imazu: seconds until every ship reaches "
                       "the meeting point (default 600)")  # fmt: skip
    imazu.add_argument("--domain-m", type=positive_float, metavar="M", help="imazu: the ship domain, a circle round "
                       "the own ship (default 50 m)")  # fmt: skip
    imazu.add_argument("--situations", type=bounded_int(1, 22, "an Imazu situation"), nargs="+", metavar="K",
                       help="imazu: these situations only (default all 22)")  # fmt: skip
    imazu.add_argument("--animate", type=bounded_int(1, 22, "an Imazu situation"), nargs="+", metavar="K",
                       help="imazu: also write these situations as GIF animations")  # fmt: skip


IMAZU_FLAGS = ("speed_mps", "tcpa_s", "domain_m", "situations", "animate")


def run_bench(args: argparse.Namespace) -> int:
    from usvnav.experiments.bench import CALM_METHODS, MAPS_SUITES, SEA_METHODS, Sea, bench, check_out

    given = [f"--{k.replace('_', '-')}" for k in IMAZU_FLAGS if getattr(args, k) is not None]
    if args.suite == "imazu":
        return _run_imazu(args)
    if given:
        raise CliError(f"{', '.join(given)}: options of bench imazu only")
    if args.suite == "traffic":
        return _run_traffic(args)

    sea = Sea(args.current, args.wind, args.vessel)
    default = SEA_METHODS if sea.active else CALM_METHODS
    methods = bench_methods(args.methods, default)
    if args.maps is not None and args.suite not in MAPS_SUITES:
        raise CliError(f"--maps: bench {args.suite} runs its own fixed maps; --maps adds maps to the "
                       f"{' and '.join(MAPS_SUITES)} suite only")  # fmt: skip
    if args.clearance_m and sea.active:
        raise CliError("--clearance-m with --current is not built yet: a margin bench is in calm water")
    check_out(args.out)
    summary = bench(args.suite, args.n, methods, args.policy, args.out, args.seed, args.maps, sea=sea,
                    clearance_m=args.clearance_m)  # fmt: skip
    print((args.out / "RESULTS.md").read_text().rstrip())
    return 0 if summary else 1


def _traffic_suite_methods(args: argparse.Namespace, known: tuple[str, ...], where: str) -> list[str]:
    """The methods of ``bench imazu`` / ``bench traffic`` (default all of ``known``), with the harbour suites'
    flags they do not take refused in one line (``where``: why)."""
    other = {"--maps": args.maps is not None, "--current": args.current, "--wind": args.wind,
             "--clearance-m": args.clearance_m is not None}  # fmt: skip
    refused = [flag for flag, given in other.items() if given]
    if refused:
        raise CliError(f"{', '.join(refused)}: bench {args.suite} {where}")
    methods = [m.strip() for m in (args.methods or ",".join(known)).split(",") if m.strip()]
    if not methods or any(m not in known for m in methods):
        raise CliError(f"--methods: bench {args.suite} runs {', '.join(known)}, got {args.methods!r}")
    return methods


def _run_imazu(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from usvnav.experiments.bench import check_out
    from usvnav.experiments.imazu import IMAZU_METHODS, ImazuSettings, run_imazu

    methods = _traffic_suite_methods(args, IMAZU_METHODS, "is on open water, in calm")
    s = ImazuSettings()
    s = replace(s, speed_mps=args.speed_mps or s.speed_mps, tcpa_s=args.tcpa_s or s.tcpa_s)
    if args.domain_m is not None:
        s = replace(s, rules=replace(s.rules, domain_radius=args.domain_m))
    check_out(args.out)
    result = run_imazu(args.out, methods, args.policy, s, args.animate, args.situations)
    print((args.out / "RESULTS.md").read_text().split("\n\n| method | rule")[0].rstrip())
    return 0 if all(m["collisions"] == 0 for m in result["summary"].values()) else 1


def _run_traffic(args: argparse.Namespace) -> int:
    from usvnav.experiments.bench import check_out
    from usvnav.experiments.traffic_bench import TRAFFIC_METHODS, run_traffic_bench

    methods = _traffic_suite_methods(args, TRAFFIC_METHODS, "runs the five harbour presets in calm, without a margin")
    check_out(args.out)

    def progress(done: int, total: int) -> None:
        if done % 25 == 0 or done == total:
            print(f"bench traffic: {done} of {total} missions", file=sys.stderr, flush=True)

    result = run_traffic_bench(args.out, args.n, methods, args.policy, args.seed, progress=progress)
    print((args.out / "RESULTS.md").read_text().rstrip())
    return 0 if result["summary"][methods[0]]["missions_with_collision"] == 0 else 1


def bench_methods(text: str | None, default: tuple[str, ...]) -> list[str]:
    """``--methods`` as a list, each once, in the order given; none, or an unknown one, is one line."""
    from usvnav.experiments.bench import METHODS

    if text is None:
        return list(default)
    methods = list(dict.fromkeys(m.strip() for m in text.split(",") if m.strip()))
    if not methods:
        raise CliError(f"--methods {text!r} names no method; give one or more of {', '.join(METHODS)}")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise CliError(f"--methods: unknown method(s) {', '.join(unknown)}; known: {', '.join(METHODS)}")
    return methods


SWEEP_NUMBERS: dict[str, tuple[str, type, Callable[[str], Any], str]] = {
    "episodes": ("--episodes", int, bounded_int(1, 100_000_000, "a number of episodes"), "episode budget of every "
                 "trial"),
    "cpus_per_trial": ("--cpus-per-trial", int, bounded_int(1, 1024, "a number of CPUs"), "CPUs per trial (1)"),
    "retries": ("--retries", int, bounded_int(0, 100, "a number of retries"), "reruns of a dead worker (3)"),
    "checkpoint_every": ("--checkpoint-every", float, positive_float, "checkpoint interval of every trial: what a "
                         "retried trial loses at most (default 60)"),
}  # fmt: skip
"""The numeric sweep options: key (of a ``--config`` file, and argparse dest) -> flag, type, the validator of the
flag, which checks the file's value too, and the help."""


def add_sweep_parser(sub: Any) -> None:
    sw = sub.add_parser("sweep", help=SUMMARIES["sweep"])
    sw.add_argument("--config", type=Path, metavar="TOML", help="a sweep file (its keys as the flags; flags win)")
    sw.add_argument("--out", type=Path, help="sweep folder (re-run it to finish an interrupted sweep)")
    sw.add_argument("--scenarios", help="comma-separated paper scenarios (default fig10a,fig10b,fig10c,fig10d)")
    sw.add_argument("--seeds", help="seeds: 0-9, 0,3,7 or 0-2,10 (default 0-9)")
    sw.add_argument("--set", action="append", metavar="KEY=V1,V2", help="sweep a setting over values (repeatable)")
    sw.add_argument("--address", help="a running Ray cluster: auto or HOST:PORT (default: a local Ray for the sweep)")
    for key, (flag, _, parse, text) in SWEEP_NUMBERS.items():
        metavar = {"metavar": "SECONDS"} if key == "checkpoint_every" else {}
        sw.add_argument(flag, dest=key, type=parse, help=text, **metavar)
    sw.add_argument("--quiet", action="store_true", help="no progress display")


SWEEP_KEYS = ("scenarios", "seeds", "episodes", "cpus_per_trial", "retries", "checkpoint_every")
"""The sweep options a ``--config`` file may also set (the flag wins)."""


def check_sweep_file(path: Path, spec: dict[str, Any]) -> None:
    """Every value of a sweep file checked as its flag is (numbers by the flag's own validator), one line naming
    the file and the key otherwise; an unknown key too."""
    from usvnav.experiments.sweep import MAPPING_KEYS

    where = f"--config {path}"
    known = sorted({*MAPPING_KEYS, "out", "address"})
    unknown = sorted(set(spec) - set(known))
    if unknown:
        raise CliError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(known)}")
    for key, (flag, kind, parse, _) in SWEEP_NUMBERS.items():
        if key not in spec:
            continue
        v = spec[key]
        numeric = int | float if kind is float else int
        if isinstance(v, bool) or not isinstance(v, numeric) or (isinstance(v, float) and not math.isfinite(v)):
            raise CliError(f"{where}: {key} = {_toml(v)}: must be {'a number' if kind is float else 'an integer'}"
                           f" (as {flag})")  # fmt: skip
        try:
            parse(repr(v) if isinstance(v, float) else str(v))
        except argparse.ArgumentTypeError as exc:
            raise CliError(f"{where}: {key} = {_toml(v)}: {str(exc).split(', got ')[0]} (as {flag})") from None
    for key in ("out", "address"):
        if key in spec and (not isinstance(spec[key], str) or not spec[key].strip()):
            raise CliError(f'{where}: {key} = {_toml(spec[key])}: must be text (as --{key}), e.g. {key} = "..."')


def _toml(v: Any) -> str:
    text = repr(v) if not isinstance(v, bool) else str(v).lower()
    return text if len(text) <= 40 else text[:37] + "..."


def resume_command(args: argparse.Namespace) -> str:
    """The command that resumes the sweep of ``args``: the same command (a sweep run again skips what finished)."""
    words = ["usvnav", "sweep"]
    if args.config is not None:
        words += ["--config", str(args.config)]
    if args.out is not None:
        words += ["--out", str(args.out)]
    for flag, key in (("--scenarios", "scenarios"), ("--seeds", "seeds"), ("--address", "address")):
        if vars(args)[key] is not None:
            words += [flag, vars(args)[key]]
    for key, (flag, *_) in SWEEP_NUMBERS.items():
        if vars(args)[key] is not None:
            words += [flag, f"{vars(args)[key]:g}" if isinstance(vars(args)[key], float) else str(vars(args)[key])]
    for setting in args.set or []:
        words += ["--set", setting]
    if args.quiet:
        words.append("--quiet")
    return shlex.join(words)


def run_sweep(args: argparse.Namespace) -> int:
    from usvnav.experiments.sweep import SweepConfig, SweepInterrupted, merge_settings, read_sweep_file, sweep

    spec = read_sweep_file(args.config) if args.config else {}
    if args.config:
        check_sweep_file(args.config, spec)
    out = args.out or (Path(spec["out"]) if "out" in spec else None)
    address = args.address or spec.get("address")
    spec.pop("out", None)
    spec.pop("address", None)
    if out is None:
        raise CliError('--out SWEEP is required (or out = "..." in the --config file)')
    spec.update({key: vars(args)[key] for key in SWEEP_KEYS if vars(args)[key] is not None})
    if args.set:
        spec["set"] = merge_settings(spec.get("set", {}), args.set)
    config = SweepConfig.from_mapping(spec, f"--config {args.config}" if args.config else "sweep")

    def log(msg: str) -> None:
        print(msg, flush=True)

    try:
        rows = sweep(config, out, address, progress=not args.quiet, log=log)
    except ConnectionError as exc:
        raise CliError(f"--address {address}: cannot reach a Ray cluster ({exc})") from None
    except SweepInterrupted as stop:
        print(f"usvnav: {stop.signal_name}: sweep stopped, {stop.finished} of {stop.total} trials finished (the "
              f"others resume from their last checkpoints); resume with: {resume_command(args)}",
              file=sys.stderr, flush=True)  # fmt: skip
        return stop.exit_code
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
        from usvnav.experiments.sweep import SweepInterrupted

        try:
            report = reproduce_over_seeds(args.out, args.seeds, full=args.full, address=args.address, log=log)
        except SweepInterrupted as stop:
            words = ["usvnav", "reproduce", "--full" if args.full else "--quick", "--out", str(args.out), "--seeds",
                     str(args.seeds), *(["--address", args.address] if args.address else [])]  # fmt: skip
            print(f"usvnav: {stop.signal_name}: reproduce stopped, {stop.finished} of {stop.total} trials of its "
                  f"sweep finished; resume with: {shlex.join(words)}", file=sys.stderr, flush=True)  # fmt: skip
            return stop.exit_code
    elif args.address:
        raise CliError("--address needs --seeds N (one seed trains in this process)")
    else:
        report = reproduce(args.out, full=args.full, seed=args.seed, log=log)
    print(f"wrote {report}")
    return 0
