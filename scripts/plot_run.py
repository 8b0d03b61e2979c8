#!/usr/bin/env python
"""Figure of a run directory: the walk seen from above and the ZMP over time.

Top: the measured support polygons (every 0.1 s), the CoG path, the reference ZMP and the
ZMP measured from the contact forces. Bottom: x and y of the reference and measured ZMP
against time, with single support shaded.

Usage:
    python scripts/plot_run.py RUN_DIR [--out FIGURE.png] [--window T0 T1]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--window", type=float, nargs=2, metavar=("T0", "T1"))
    args = ap.parse_args(argv)
    path = args.run_dir / "timeseries.npz"
    if not path.is_file():
        print(f"plot_run: {path} does not exist (expected a `zmpwalk run` directory)")
        return 2
    ts = np.load(path)
    t = ts["t"]
    keep = np.ones(len(t), dtype=bool)
    if args.window:
        keep = (t >= args.window[0]) & (t <= args.window[1])
    fig = plt.figure(figsize=(12, 7))
    grid = fig.add_gridspec(3, 1, height_ratios=(1.3, 1, 1))
    top = fig.add_subplot(grid[0])
    for k in np.flatnonzero(keep)[::50]:
        poly = ts["support_polygon"][k]
        poly = poly[np.isfinite(poly).all(axis=1)]
        if len(poly) >= 3:
            closed = np.vstack([poly, poly[:1]])
            top.plot(closed[:, 0], closed[:, 1], color="0.75", lw=0.6)
    top.plot(*ts["cog"][keep, :2].T, color="tab:green", lw=1.2, label="CoG")
    top.plot(*ts["zmp_ref"][keep].T, color="tab:blue", lw=1.2, label="ZMP reference")
    top.plot(*ts["zmp_measured"][keep].T, color="tab:red", lw=0.8, label="ZMP measured")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.legend(loc="upper left", ncols=3, fontsize=8)
    name = args.run_dir.name
    summary = args.run_dir / "summary.json"
    if summary.is_file():
        scen = json.loads(summary.read_text()).get("scenario")
        name = (scen.get("name") if isinstance(scen, dict) else scen) or name
    top.set_title(f"{name}: from above (grey: measured support every 0.1 s)")
    single = ts["foot_phase"].sum(axis=1) == 1 if "foot_phase" in ts else np.zeros(len(t), bool)
    for i, axis in enumerate("xy"):
        ax = fig.add_subplot(grid[1 + i])
        ax.fill_between(t[keep], 0, 1, where=single[keep], transform=ax.get_xaxis_transform(),
                        color="0.92", lw=0)  # fmt: skip
        ax.plot(t[keep], ts["zmp_ref"][keep, i], color="tab:blue", lw=1.0, label="reference")
        ax.plot(t[keep], ts["zmp_measured"][keep, i], color="tab:red", lw=0.7, label="measured")
        ax.set_ylabel(f"ZMP {axis} [m]")
        if i == 0:
            ax.legend(loc="upper left", fontsize=8, ncols=2)
    ax.set_xlabel("t [s] (shaded: single support)")
    fig.tight_layout()
    out = args.out or args.run_dir / "walk.png"
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
