#!/usr/bin/env python
"""The max_push study: the largest 0.1 s torso push the walking biped survives, per direction
and gait phase, by bisection (``scenarios/max_push.toml``), and its figure.

For each direction (forward, backward, left, right) and each phase of the step (the time
after the 5th step's lift-off: early, mid and late single support, and double support), the
study's bisection of ``disturbances.0.magnitude`` runs as one ``zmpwalk sweep`` with the
direction and start time set (``--set disturbances.0.force`` and ``.start``). Its output
directory holds one sweep per case (``<direction>_<phase>/``), ``max_push.csv`` (direction,
phase, start, largest passing and smallest failing magnitude [N], the impulse [N·s]) and
``max_push.png`` (largest surviving push against the phase, one line per direction, with the
bracket as an error bar). ``--plot-only`` redraws from an existing ``max_push.csv``.

Usage:
    python scripts/max_push.py [--workers N] [--out DIR] [--iterations K] [--plot-only]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from zmpwalk.sweep import load_sweep, run_sweep

REPO = Path(__file__).resolve().parents[1]
STUDY = REPO / "scenarios" / "max_push.toml"
DIRECTIONS = {
    "forward": (1.0, 0.0, 0.0),
    "backward": (-1.0, 0.0, 0.0),
    "left": (0.0, 1.0, 0.0),
    "right": (0.0, -1.0, 0.0),
}
STEP_START = 3.4  # [s] lift-off of the probe's 5th step (the right foot swings)
PHASES = (0.05, 0.2, 0.35, 0.5, 0.62)  # [s] after it: single support 0-0.6, double 0.6-0.7
DURATION = 0.1  # [s] the probe's push


def run(out: Path, workers: int, iterations: int | None) -> list[dict]:
    spec = load_sweep(STUDY)
    if iterations is not None:
        spec = dataclasses.replace(spec, bisect={**spec.bisect, "iterations": iterations})
    rows = []
    for name, direction in DIRECTIONS.items():
        for phase in PHASES:
            start = round(STEP_START + phase, 6)
            case = dataclasses.replace(
                spec,
                common=(
                    *spec.common,
                    f"disturbances.0.force=[{direction[0]}, {direction[1]}, {direction[2]}]",
                    f"disturbances.0.start={start}",
                ),
            )
            summary = run_sweep(case, out / f"{name}_{phase:g}", workers=workers, resume=True)
            low, high = summary["largest_passing"], summary["smallest_failing"]
            rows.append({"direction": name, "phase": phase, "start": start,
                         "largest_passing": low, "smallest_failing": high,
                         "impulse": low * DURATION})  # fmt: skip
            print(f"{name:8s} phase {phase:4.2f} s: survives {low:6.1f} N, falls at "
                  f"{high:6.1f} N ({low * DURATION:.1f} N·s)", flush=True)  # fmt: skip
    with (out / "max_push.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return rows


def plot(rows: list[dict], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name in DIRECTIONS:
        mine = [r for r in rows if r["direction"] == name]
        phase = [float(r["phase"]) for r in mine]
        low = [float(r["largest_passing"]) for r in mine]
        high = [float(r["smallest_failing"]) for r in mine]
        bar = [h - lo for h, lo in zip(high, low, strict=True)]
        ax.errorbar(phase, low, yerr=[[0.0] * len(low), bar], marker="o", capsize=3, label=name)
    ax.axvspan(0.6, 0.7, color="0.9", label="double support")
    ax.set_xlabel("push start after the 5th step's lift-off [s]")
    ax.set_ylabel("largest surviving push [N] for 0.1 s")
    ax.set_xlim(0.0, 0.7)
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("biped_walk: largest torso push survived (bar: up to the first failure)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("sweeps/max_push"))
    ap.add_argument("--iterations", type=int, help="bisection rounds (default: the study's)")
    ap.add_argument("--plot-only", action="store_true")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.plot_only:
        path = args.out / "max_push.csv"
        if not path.is_file():
            print(f"max_push: {path} does not exist (run without --plot-only first)")
            return 2
        rows = list(csv.DictReader(path.open()))
    else:
        rows = run(args.out, args.workers, args.iterations)
    plot(rows, args.out / "max_push.png")
    print(f"wrote {args.out / 'max_push.csv'} and {args.out / 'max_push.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
