#!/usr/bin/env python
"""Benchmark: the closed loop's wall time per simulated second against physics alone.

Runs a walking scenario (default ``biped_walk``) with recording on, then, in the same process,
steps the same compiled model the same number of physics steps with the run's logged torques
(``mj_step`` only: no controller, no measurement, no logging). The ratio of the two wall times
is what the loop costs on top of MuJoCo; the per-stage breakdown (planner, tracking, physics,
measurement and logging, recording) comes from the run's own clock (``summary.json``'s
``stage_times``). The kernels are compiled by a short warm-up run first, so compile time is
not counted.

``--repeat N`` runs both N times and keeps the fastest of each: other work on the machine only
ever slows a run down, so the fastest is the least disturbed.

``--write-docs`` replaces the scenario's section of ``docs/performance.md`` (between its
``bench_loop:SCENARIO`` markers) with this run's table, naming the command, the date, the CPU
and the versions.

Usage:
    python scripts/bench_loop.py [SCENARIO] [--set KEY=VALUE ...] [--no-record] [--repeat N]
        [--json OUT] [--write-docs]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import mujoco

from docgen import DOCS, provenance, table, write_section
from zmpwalk.errors import ZmpwalkError
from zmpwalk.recording import NullRecorder, RerunRecorder
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario


def physics_only(result, scenario) -> float:
    """Wall time [s] of the run's physics steps alone, replaying its logged ctrl."""
    model = result.model
    data = mujoco.MjData(model)
    data.qpos[:] = result.timeseries["qpos"][0]
    data.qvel[:] = result.timeseries["qvel"][0]
    mujoco.mj_forward(model, data)
    n_sub = round(scenario.sim.control_period / model.opt.timestep)
    ctrl = result.timeseries["ctrl"]
    start = time.perf_counter()
    for row in ctrl:
        data.ctrl[:] = row
        for _ in range(n_sub):
            mujoco.mj_step(model, data)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="biped_walk")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key by its dotted path, as zmpwalk run "
        '(planner.formulation="appended")',
    )
    ap.add_argument("--no-record", action="store_true")
    ap.add_argument(
        "--repeat",
        type=int,
        default=1,
        metavar="N",
        help="runs of each (closed loop, physics alone); the fastest is reported",
    )
    ap.add_argument("--json", type=Path)
    ap.add_argument(
        "--write-docs", action="store_true", help="write the table into docs/performance.md"
    )
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1, got {args.repeat}")
    try:  # a bad scenario or --set: one line, exit 2 (as ``zmpwalk run``)
        scenario = load_scenario(args.scenario, overrides=args.set)
    except ZmpwalkError as exc:
        print(f"bench_loop: error: {exc}", file=sys.stderr)
        return 2
    run_scenario(load_scenario(args.scenario, overrides=[*args.set, "duration=0.1"]))  # warm-up
    best = None
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            recorder = NullRecorder() if args.no_record else RerunRecorder(Path(tmp) / "r.rrd")
            start = time.perf_counter()
            result = run_scenario(scenario, recorder=recorder)
            recorder.close()
            total = time.perf_counter() - start
            # the loop itself (the run's own clock) plus the recording written after it; the
            # set-up before the loop (model, gait, multibody correction pass) is reported apart
            loop = result.summary["wall_time"] + result.summary["stage_times"]["recording"]
            rrd_bytes = 0 if args.no_record else (Path(tmp) / "r.rrd").stat().st_size
        if best is None or loop < best[1]:
            best = (result, loop, total, rrd_bytes)
    result, loop, total, rrd_bytes = best
    sim = result.summary["simulated_time"]
    physics = min(physics_only(result, scenario) for _ in range(args.repeat))
    stages = result.summary["stage_times"]
    report = {
        "scenario": args.scenario,
        "status": result.status.value,
        "simulated_s": sim,
        "loop_wall_per_sim_s": loop / sim,
        "setup_s": total - loop,
        "physics_wall_per_sim_s": physics / sim,
        "loop_over_physics": loop / physics,
        "realtime_factor": sim / loop,
        "stage_share": {k: v / loop for k, v in stages.items()},
        "stage_ms_per_tick": {k: 1e3 * v / result.summary["ticks"] for k, v in stages.items()},
        "recording_mb_per_sim_s": rrd_bytes / 1e6 / sim,
        "machine": platform.processor() or platform.machine(),
        "python": sys.version.split()[0],
        "mujoco": mujoco.__version__,
    }
    print(f"{args.scenario}: {sim:.1f} s simulated, status {report['status']}")
    rt = sim / loop
    print(f"  closed loop   {loop / sim:8.3f} s wall per simulated s  ({rt:.2f}x real time)")
    print(f"  physics only  {physics / sim:8.3f} s wall per simulated s  ({sim / physics:.1f}x)")
    print(f"  ratio         {loop / physics:8.1f}x (closed loop / physics)")
    print(f"  set-up        {total - loop:8.3f} s before the loop (gait, multibody pass)")
    ticks = result.summary["ticks"]
    for k, v in stages.items():
        print(f"  {k:<12} {1e3 * v / ticks:8.3f} ms/tick  {100 * v / loop:5.1f} %")
    if rrd_bytes:
        print(f"  recording     {report['recording_mb_per_sim_s']:8.3f} MB per simulated s")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    if args.write_docs:
        command = " ".join(
            ["python scripts/bench_loop.py", args.scenario]
            + [f"--set {s}" for s in args.set]
            + (["--no-record"] if args.no_record else [])
            + [f"--repeat {args.repeat}"]
        )
        write_section(
            DOCS / "performance.md",
            f"bench_loop:{args.scenario}" + "".join(f" --set {s}" for s in args.set),
            provenance(command) + _docs(report),
        )
    return 0


def _docs(report: dict) -> str:
    """The Markdown table and totals of one scenario in docs/performance.md."""
    rows = [
        [k, f"{report['stage_ms_per_tick'][k]:.3f}", f"{100 * share:.0f} %"]
        for k, share in report["stage_share"].items()
    ]
    body = table(["stage", "per control tick [ms]", "share of the loop"], rows)
    body += (
        f"\n- closed loop: {report['realtime_factor']:.1f}× real time "
        f"({report['loop_wall_per_sim_s']:.3f} s of wall time per simulated second, "
        f"{report['simulated_s']:g} s simulated, status {report['status']});\n"
        f"- physics alone (the same model and steps, the run's torques replayed): "
        f"{1 / report['physics_wall_per_sim_s']:.0f}× real time; the loop costs "
        f"{report['loop_over_physics']:.1f}× the physics;\n"
        f"- set-up before the loop: {report['setup_s']:.2f} s"
    )
    if report["recording_mb_per_sim_s"]:
        body += f"; recording {report['recording_mb_per_sim_s']:.2f} MB per simulated second"
    return body + ".\n"


if __name__ == "__main__":
    sys.exit(main())
