#!/usr/bin/env python
"""Benchmark: a sweep's throughput with N workers against 1 worker, in the same process.

Runs the same sweep (default: 8 variants of a 4 s biped_walk, seeds 0-7) once with one worker
and once with ``--workers`` (default 2) on the local process pool, each into a fresh
directory, and prints the wall times, the variants per minute and their ratio. Both runs use
fresh worker processes, which each compile the kernels on their first variant (numba's disk
cache makes that a load), so the ratio is what a user gets from ``zmpwalk sweep --workers N``.
The two ``results.csv`` must agree (timing columns aside).

Usage:
    python scripts/bench_sweep.py [--workers N] [--variants K] [--duration S] [--json OUT]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from zmpwalk.sweep import load_sweep, run_sweep

TIMING = {"solver_time_median", "solver_time_p99", "realtime_factor", "wall_time"}


def _sweep_file(directory: Path, variants: int, duration: float) -> Path:
    path = directory / "bench_sweep.toml"
    seeds = ", ".join(str(k) for k in range(variants))
    path.write_text(
        'description = "sweep benchmark"\n'
        'base = "biped_walk"\n'
        f'set = ["duration={duration}", "gait.n_steps=4"]\n'
        f"[grid]\nseed = [{seeds}]\n"
    )
    return path


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "results.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--variants", type=int, default=8)
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if args.workers < 2 or args.variants < 1 or args.duration <= 0:
        ap.error("need --workers ≥ 2, --variants ≥ 1 and --duration > 0")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        spec = load_sweep(_sweep_file(root, args.variants, args.duration))
        walls = {}
        for n in (1, args.workers):
            start = time.perf_counter()
            summary = run_sweep(spec, root / f"w{n}", workers=n)
            walls[n] = time.perf_counter() - start
            if summary.get("errors"):
                print(f"{summary['errors']} variant(s) raised with {n} worker(s)", file=sys.stderr)
                return 1
        same = _rows(root / "w1") == _rows(root / f"w{args.workers}")
    ratio = walls[1] / walls[args.workers]
    report = {
        "variants": args.variants,
        "variant_duration_s": args.duration,
        "cpus": os.cpu_count(),
        "wall_1_worker_s": walls[1],
        f"wall_{args.workers}_workers_s": walls[args.workers],
        "throughput_ratio": ratio,
        "results_identical": same,
    }
    print(f"{args.variants} variants of {args.duration:g} s biped_walk on {os.cpu_count()} CPUs")
    for n, wall in walls.items():
        print(f"  {n} worker(s)  {wall:7.1f} s   {60 * args.variants / wall:6.1f} variants/min")
    print(f"  throughput ratio {ratio:.2f}x ({args.workers} workers / 1)")
    print(f"  results.csv identical (timing columns aside): {same}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
