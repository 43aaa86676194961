"""Fingerprint the trained behaviour of the paper scenarios, to show a refactor changed nothing.

Trains each scenario through the command line (``usvnav train KIND --scenario NAME --seed S``: the stable
contract of SPEC 7, so the same script runs against any version of the package) and records what a behaviour
change would move: episodes, env steps and gradient updates to the end of training, the greedy rollout's
outcome, steps and leader path length, and a SHA-256 of the trained policy's weights. ``--compare`` checks a
fresh run against a stored fingerprint and exits 1 on any difference. Usage::

    python benchmarks/behaviour_fingerprint.py --out fp.json                 # all scenarios, seed 0
    python benchmarks/behaviour_fingerprint.py --compare docs/results/behaviour_fingerprint_seed0.json
    python benchmarks/behaviour_fingerprint.py --src /path/to/other/checkout/src --out old.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from usvnav.machine import cpu_model

SCENARIOS = "fig10a,fig10b,fig10c,fig10d,fig12a,fig12b,fig14a,fig14b,fig14c,fig14d,fig16,fig17a,fig17b"
KIND = {"fig10": "single"}


def weights_sha256(policy: Path) -> str:
    from safetensors.numpy import load_file

    tensors = load_file(str(policy))
    h = hashlib.sha256()
    for name in sorted(tensors):
        h.update(name.encode())
        h.update(tensors[name].tobytes())
    return h.hexdigest()


def run_one(name: str, seed: int, root: Path, src: str | None) -> dict[str, Any]:
    kind = KIND.get(name[:5], "formation")
    out = root / f"{name}-seed{seed}"
    env = dict(os.environ, MPLBACKEND="Agg")
    if src:
        env["PYTHONPATH"] = src
    cmd = [sys.executable, "-m", "usvnav.cli", "train", kind, "--scenario", name, "--seed", str(seed)]
    proc = subprocess.run([*cmd, "--out", str(out), "--quiet"], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{name}: {' '.join(cmd)} failed: {proc.stderr.strip()[-500:]}")
    summary = json.loads((out / "summary.json").read_text())
    result = json.loads((out / "eval.json").read_text())
    return {
        "scenario": name,
        "seed": seed,
        "solved": summary["solved"],
        "episodes": summary["episodes"],
        "env_steps": summary["env_steps"],
        "updates": summary["updates"],
        "first_solved_env_steps": summary["first_solved_env_steps"],
        "eval_success": result["success"],
        "eval_collision": result["collision"],
        "eval_steps": result["steps"],
        "path_px": round(result["metrics"]["path_length_px"], 6),
        "weights_sha256": weights_sha256(out / "policy.safetensors"),
        "wall_s": round(summary["wall_s"], 1),
        "cpu": cpu_model(),
    }


COMPARED = (
    "solved",
    "episodes",
    "env_steps",
    "updates",
    "first_solved_env_steps",
    "eval_success",
    "eval_collision",
    "eval_steps",
    "path_px",
    "weights_sha256",
)


def compare(rows: list[dict[str, Any]], reference: list[dict[str, Any]]) -> list[str]:
    ref = {(r["scenario"], r["seed"]): r for r in reference}
    diffs = []
    for r in rows:
        old = ref.get((r["scenario"], r["seed"]))
        if old is None:
            diffs.append(f"{r['scenario']} seed {r['seed']}: not in the reference")
            continue
        for key in COMPARED:
            if r[key] != old[key]:
                diffs.append(f"{r['scenario']} seed {r['seed']}: {key} {old[key]!r} -> {r[key]!r}")
    return diffs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=SCENARIOS)
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--src", help="PYTHONPATH for the trainings (another checkout's src/)")
    ap.add_argument("--out", help="write the fingerprint JSON here")
    ap.add_argument("--compare", help="a stored fingerprint JSON; exit 1 on any difference")
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="usvnav-fingerprint-"))
    jobs = [(s, int(seed)) for s in args.scenarios.split(",") for seed in args.seeds.split(",")]
    with ThreadPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(lambda j: run_one(j[0], j[1], root, args.src), jobs))
    print("| scenario | seed | solved | episodes | env steps | updates | greedy | steps | path px | weights |")
    print("|---|---:|---|---:|---:|---:|---|---:|---:|---|")
    for r in rows:
        ev = "success" if r["eval_success"] else ("collision" if r["eval_collision"] else "no arrival")
        print(
            f"| {r['scenario']} | {r['seed']} | {r['solved']} | {r['episodes']:,} | {r['env_steps']:,} | "
            f"{r['updates']:,} | {ev} | {r['eval_steps']} | {r['path_px']:.1f} | {r['weights_sha256'][:12]} |"
        )
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")
    if args.compare:
        diffs = compare(rows, json.loads(Path(args.compare).read_text()))
        print("\n".join(diffs) if diffs else f"identical to {args.compare} on {len(rows)} runs")
        sys.exit(1 if diffs else 0)


if __name__ == "__main__":
    main()
