#!/usr/bin/env python
"""RHC against the preview-control baseline, on the same scenarios and the same tracking layer.

Each scenario runs three times: ``rhc`` (the seed's point mass with the ZMP as an input,
C/GMRES every tick from the measured CoM, and the seed's swing-leg RHC planning each swing, as
the bundled walks run), ``rhc-path`` (the same CoG RHC, the swing foot on its path by PD) and
``preview`` (Kajita's ZMP preview control on the linear inverted pendulum at constant height,
run as a pattern the tracking layer follows with CoM feedback; the swing foot on its path).
All feed the same floating-base computed torque and the same multibody ZMP correction.
Printed per run, over single-support ticks (debounced contact, 20 ms around contact changes
excluded, as the criteria):

- ZMP margin: the measured ZMP's 1st-percentile distance inside the support [mm];
- tracking: RMS of measured − reference ZMP [mm];
- ankle torque: peak and RMS over the ankle pitch and roll motors, whole run [N·m];
- CoG height variation: max − min of the CoM height after the start delay [mm];
- solve: the CoG planner's median and p99 time per tick [ms] (the swing-leg RHC's apart).

Usage:
    python scripts/compare_planners.py [SCENARIO ...] [--json OUT.json] [--markdown]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario

DEFAULT = ("biped_walk", "biped_step_in_place", "biped_turn", "biped_lateral")


# the planners compared: label → overrides (the RHC with the seed's swing-leg RHC, as the
# bundled walks run; the RHC with the swing foot on its path; the preview baseline, whose swing
# foot follows its path too)
PLANNERS = {
    "rhc": ['planner.kind="rhc"', "planner.swing_leg=true"],
    "rhc-path": ['planner.kind="rhc"', "planner.swing_leg=false"],
    "preview": ['planner.kind="preview"'],
}


def row(name: str, planner: str) -> dict:
    scenario = load_scenario(name, overrides=PLANNERS[planner])
    result = run_scenario(scenario)
    ts = result.timeseries
    m = result.summary["metrics"]
    names = [n for n in _actuator_names(result.model) if "ankle" in n]
    cols = [_actuator_names(result.model).index(n) for n in names]
    ankle = np.abs(ts["ctrl"][:, cols] * result.model.actuator_gear[cols, 0])
    late = ts["t"] >= scenario.gait.start_delay
    z = ts["cog"][late, 2]
    solve = ts["solver_time"][np.isfinite(ts["solver_time"])]
    return {
        "scenario": name,
        "planner": planner,
        "status": result.status.value,
        "passed": bool(result.summary["passed"]),
        "zmp_margin_p1_mm": 1e3 * m["min_ss_zmp_margin_p1"],
        "tracking_rms_mm": 1e3 * m["max_ss_zmp_tracking_rms"],
        "ankle_peak_nm": float(ankle.max()),
        "ankle_rms_nm": float(np.sqrt(np.mean(ankle**2))),
        "cog_height_variation_mm": 1e3 * float(z.max() - z.min()),
        "solve_median_ms": 1e3 * float(np.median(solve)),
        "solve_p99_ms": 1e3 * float(np.percentile(solve, 99)),
    }


def _actuator_names(model) -> list[str]:
    return [model.actuator(i).name for i in range(model.nu)]


COLUMNS = (
    ("scenario", "{}"),
    ("planner", "{}"),
    ("status", "{}"),
    ("zmp_margin_p1_mm", "{:.1f}"),
    ("tracking_rms_mm", "{:.1f}"),
    ("ankle_peak_nm", "{:.1f}"),
    ("ankle_rms_nm", "{:.1f}"),
    ("cog_height_variation_mm", "{:.1f}"),
    ("solve_median_ms", "{:.3f}"),
    ("solve_p99_ms", "{:.3f}"),
)
HEADERS = (
    "scenario", "planner", "status", "ZMP margin p1 [mm]", "tracking RMS [mm]",
    "ankle peak [N·m]", "ankle RMS [N·m]", "CoG Δz [mm]", "solve median [ms]",
    "solve p99 [ms]",
)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=list(DEFAULT))
    ap.add_argument("--json", type=Path)
    ap.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = ap.parse_args(argv)
    rows = []
    for name in args.scenarios:
        for planner in PLANNERS:
            rows.append(row(name, planner))
            print(f"ran {name} with {planner}", file=sys.stderr)
    cells = [[fmt.format(r[k]) for k, fmt in COLUMNS] for r in rows]
    if args.markdown:
        print("| " + " | ".join(HEADERS) + " |")
        print("|" + "---|" * len(HEADERS))
        for c in cells:
            print("| " + " | ".join(c) + " |")
    else:
        widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(HEADERS)]
        print("  ".join(h.ljust(w) for h, w in zip(HEADERS, widths, strict=True)))
        for c in cells:
            print("  ".join(v.ljust(w) for v, w in zip(c, widths, strict=True)))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
