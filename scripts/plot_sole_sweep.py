#!/usr/bin/env python
"""Figure of the sole study (``zmpwalk sweep scenarios/sole_sweep.toml``).

Each variant is a point at its sole's length and width: filled when the walk passed every
criterion, hollow when it missed one, a cross when it fell. The dashed box is the sole the
measured ZMP sway needs (median over the variants); the dotted one the model-only prediction of
``zmpwalk reproduce biped-zmp`` (C/GMRES), given with --predicted.

Usage:
    python scripts/plot_sole_sweep.py SWEEP_OUT [--predicted L W] [--out FIGURE.png]
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep_out", type=Path)
    ap.add_argument("--predicted", type=float, nargs=2, metavar=("L", "W"))
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    path = args.sweep_out / "results.csv"
    if not path.is_file():
        print(f"plot_sole_sweep: {path} does not exist (expected a `zmpwalk sweep` output)")
        return 2
    rows = list(csv.DictReader(path.open()))
    fig, ax = plt.subplots(figsize=(7, 5))
    sway = []
    for r in rows:
        length = float(r["robot_variation.sole_length"])
        width = float(r["robot_variation.sole_width"])
        if r["status"] != "ok":
            ax.plot(length, width, "x", color="tab:red", ms=10, mew=2)
            continue
        passed = r["passed"] == "True"
        ax.plot(length, width, "o", ms=10, color="tab:green",
                mfc="tab:green" if passed else "none", mew=2)  # fmt: skip
        sway.append((float(r["zmp_sway_sole_length"]), float(r["zmp_sway_sole_width"])))
    if sway:
        need = np.median(np.array(sway), axis=0)
        ax.add_patch(
            Rectangle(
                (0, 0),
                *need,
                fill=False,
                ls="--",
                color="tab:blue",
                label=f"measured ZMP sway needs {need[0]:.3f} × {need[1]:.3f} m",
            )
        )
    if args.predicted:
        lp, wp = args.predicted
        ax.add_patch(Rectangle((0, 0), lp, wp, fill=False, ls=":", color="k",
                               label=f"model-only prediction {lp:.3f} × {wp:.3f} m"))  # fmt: skip
    ax.plot([], [], "o", color="tab:green", label="passed every criterion")
    ax.plot([], [], "o", color="tab:green", mfc="none", label="walked, missed a criterion")
    ax.plot([], [], "x", color="tab:red", label="fell")
    ax.set_xlim(0, 0.25)
    ax.set_ylim(0, 0.14)
    ax.set_xlabel("sole length [m]")
    ax.set_ylabel("sole width [m]")
    ax.set_title("biped_walk over sole sizes (the seed's §3.4.1 sole-design index)")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    out = args.out or args.sweep_out / "sole_sweep.png"
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
