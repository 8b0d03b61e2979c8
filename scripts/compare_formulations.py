#!/usr/bin/env python
"""The appended formulation against the decoupled one and the LIPM preview baseline.

Each scenario (default ``biped_walk`` and ``quadruped_trot``) runs with
``planner.formulation = "appended"`` (one RHC of the CoG with the swinging leg appended, the
seed's eq. 4.11), ``"decoupled"`` (the CoG RHC, then the swing-leg RHC along its plan: the
bundled scenarios' own setting of ``planner.swing_leg``) and ``planner.kind = "preview"``
(Kajita's preview control on the linear inverted pendulum; the swing feet on their paths). A
run the formulation does not support is listed with the scenario error's message. Printed
per run:

- passed / status: the scenario's criteria;
- ZMP margin: the measured ZMP's 1st-percentile distance inside the support in single
  support [mm]; tracking: RMS of measured − reference ZMP there [mm] (the criteria's values);
- swing clearance: over each swing (a foot off the ground by the debounced contact), the
  lowest of the swings' highest sole points [mm], and the lowest sole point in the middle
  half of the swings [mm] (scuffing shows here; the ends of a swing are on the ground);
- touchdown: the measured touchdowns' (the raw per-tick contact: the debounced one lags by
  its 40 ms) mean and largest |time − planned time| [ms] (biped; planned: the gait's phase
  ends);
- torque: peak and RMS over every motor [N·m];
- residual: the planner's optimality residual per tick, median and 99th percentile;
- solve: the planner's time per tick (the swing-leg RHC's added in the decoupled runs),
  median and 99th percentile [ms].

Usage:
    python scripts/compare_formulations.py [SCENARIO ...] [--set KEY=VALUE ...]
        [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from zmpwalk.errors import ZmpwalkError
from zmpwalk.metrics import TOUCHDOWN_DEBOUNCE, debounce
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario

DEFAULT = ("biped_walk", "quadruped_trot")
FORMULATIONS = {
    "appended": ['planner.kind="rhc"', 'planner.formulation="appended"'],
    "decoupled": ['planner.kind="rhc"', 'planner.formulation="decoupled"'],
    "preview": ['planner.kind="preview"', "planner.swing_leg=false"],
}


def _quantile(v: np.ndarray, p: float) -> float:
    v = v[np.isfinite(v)]
    return float(np.quantile(v, p)) if v.size else math.nan


def _metric(metrics: dict, key: str) -> float:
    """A run metric, NaN where the run has none (absent, or None: a trot's sole metrics)."""
    value = metrics.get(key)
    return math.nan if value is None else float(value)


def _swings(phase: np.ndarray) -> list[tuple[int, int, int]]:
    """(first, last + 1, foot) ticks of each swing: a foot off the ground between contacts."""
    out = []
    for f in range(phase.shape[1]):
        c = phase[:, f].astype(int)
        lifts = np.flatnonzero((c[:-1] == 1) & (c[1:] == 0)) + 1
        lands = np.flatnonzero((c[:-1] == 0) & (c[1:] == 1)) + 1
        for a in lifts:
            later = lands[lands > a]
            if later.size:
                out.append((int(a), int(later[0]), f))
    return out


def _touchdown_errors(scenario, t: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """|measured − planned| touchdown times [s] of a biped walk (planned: each single support
    ends ``single_support`` after it starts, every ``single_support + double_support`` from
    the start delay and the first double support)."""
    g = scenario.gait
    if g.kind != "walk":
        return np.array([])
    period = g.single_support + g.double_support
    planned = g.start_delay + g.double_support + g.single_support + period * np.arange(g.n_steps)
    measured = []
    for f in range(phase.shape[1]):
        c = phase[:, f].astype(int)
        measured += list(t[np.flatnonzero((c[:-1] == 0) & (c[1:] == 1)) + 1])
    if not measured:
        return np.array([])
    return np.array([np.min(np.abs(np.array(measured) - p)) for p in planned if p < t[-1]])


def row(name: str, label: str, overrides: list[str]) -> dict:
    out = {"scenario": name, "formulation": label}
    scenario = load_scenario(name, overrides=[*FORMULATIONS[label], *overrides])
    try:
        result = run_scenario(scenario)
    except ZmpwalkError as exc:
        return out | {"status": "n/a", "note": str(exc)}
    ts, m = result.timeseries, result.summary["metrics"]
    period = scenario.sim.control_period
    phase = debounce(ts["foot_contact"], max(1, round(TOUCHDOWN_DEBOUNCE / period)))
    heights = ts["foot_position"][:, :, 2]
    peaks, middles = [], []
    for a, b, f in _swings(phase):
        peaks.append(heights[a:b, f].max())
        q = (b - a) // 4
        if b - a >= 4:
            middles.append(heights[a + q : b - q, f].min())
    td = _touchdown_errors(scenario, ts["t"], ts["foot_contact"])  # raw: the debounce lags
    torque = np.abs(ts["ctrl"] * result.model.actuator_gear[:, 0])
    solve = ts["solver_time"] + np.nan_to_num(ts["swing_solve_time"])
    return out | {
        "status": result.status.value,
        "passed": bool(result.summary["passed"]),
        "zmp_margin_p1_mm": 1e3 * _metric(m, "min_ss_zmp_margin_p1"),
        "tracking_rms_mm": 1e3 * _metric(m, "max_ss_zmp_tracking_rms"),
        "swing_peak_min_mm": 1e3 * min(peaks) if peaks else math.nan,
        "swing_middle_min_mm": 1e3 * min(middles) if middles else math.nan,
        "touchdown_mean_ms": 1e3 * float(td.mean()) if td.size else math.nan,
        "touchdown_max_ms": 1e3 * float(td.max()) if td.size else math.nan,
        "torque_peak_nm": float(torque.max()),
        "torque_rms_nm": float(np.sqrt(np.mean(torque**2))),
        "residual_median": _quantile(ts["opt_error"], 0.5),
        "residual_p99": _quantile(ts["opt_error"], 0.99),
        "solve_median_ms": 1e3 * _quantile(solve, 0.5),
        "solve_p99_ms": 1e3 * _quantile(solve, 0.99),
    }


COLUMNS = (
    ("scenario", "scenario", "{}"),
    ("formulation", "formulation", "{}"),
    ("status", "status", "{}"),
    ("passed", "passed", "{}"),
    ("zmp_margin_p1_mm", "ZMP margin p1 [mm]", "{:.1f}"),
    ("tracking_rms_mm", "tracking RMS [mm]", "{:.1f}"),
    ("swing_peak_min_mm", "swing peak, min [mm]", "{:.1f}"),
    ("swing_middle_min_mm", "mid-swing low [mm]", "{:.1f}"),
    ("touchdown_mean_ms", "touchdown |Δt| mean [ms]", "{:.0f}"),
    ("touchdown_max_ms", "touchdown |Δt| max [ms]", "{:.0f}"),
    ("torque_peak_nm", "torque peak [N·m]", "{:.1f}"),
    ("torque_rms_nm", "torque RMS [N·m]", "{:.1f}"),
    ("residual_median", "residual median", "{:.3g}"),
    ("residual_p99", "residual p99", "{:.3g}"),
    ("solve_median_ms", "solve median [ms]", "{:.3f}"),
    ("solve_p99_ms", "solve p99 [ms]", "{:.3f}"),
)


def markdown(rows: list[dict]) -> str:
    """The rows as a Markdown table (a run that did not run: its note in a line below)."""
    lines = ["| " + " | ".join(h for _, h, _ in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    notes = []
    for r in rows:
        cells = []
        for key, _, fmt in COLUMNS:
            v = r.get(key)
            cells.append("—" if v is None else fmt.format(v))
        lines.append("| " + " | ".join(cells) + " |")
        if "note" in r:
            notes.append(f"- {r['scenario']} / {r['formulation']}: {r['note']}")
    return "\n".join(lines + (["", *notes] if notes else []))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=list(DEFAULT))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scenario override for every run (duration=3)")  # fmt: skip
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    rows = []
    try:
        for name in args.scenarios:
            for label in FORMULATIONS:
                rows.append(row(name, label, args.set))
                print(f"ran {name} with {label}", file=sys.stderr)
    except ZmpwalkError as exc:
        print(f"compare_formulations: error: {exc}", file=sys.stderr)
        return 2
    print(markdown(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
