"""Long-run benchmark: a biped walk of DURATION seconds stays flat (issue 9).

    python scripts/bench_long_run.py [--duration 120] [--out DIR]

Runs ``biped_walk`` with as many steps as fit in the duration, recording to a file, and checks:

- memory: the resident set size, read from ``/proc/self/statm`` at every progress call (every
  0.1 s of simulated time), grows by at most 20 MB after the first 10 s (the logged arrays are
  preallocated and their pages committed before the loop, so anything growing is a leak);
- recording: recordings of the run's first 10 %, 50 % and 100 % grow by the same bytes per
  simulated second (within 10 %) from 10 to 50 % as from 50 to 100 %: linearly; the run's own
  recording is the size of the 100 % one;
- residual: the RHC's opt_error stays below 100 and its 99th percentile over the last sixth
  of the walk is within twice that over the first sixth (plus 1);
- the walk ends ``ok`` with no solver fallback and no rejected torque.

``--out DIR`` keeps the run directory (summary.json, timeseries.npz, recording.rrd, ...) and
the prefix recordings.

Prints the measurements as JSON and exits 1 when a check fails. The test suite runs it at
20 s (tests/test_hardening.py); the 120 s of the issue take about a minute here (54 s: 34 s
of loop, the rest the set-up, the recording and its prefixes), so they are this benchmark
rather than a test. Measured: memory +7.9 MB after 10 s, recording 0.556 then 0.554 MB per
simulated second, residual p99 7.2 in the first sixth and 6.5 in the last.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from zmpwalk.recording import RerunRecorder
from zmpwalk.robot import load_robot
from zmpwalk.run_record import record_run
from zmpwalk.rundir import write_run_dir
from zmpwalk.scenario import load_scenario, scenario_to_toml
from zmpwalk.simulation import run_scenario

STEP_PERIOD = 0.7  # [s] single + double support of biped_walk
REST = 1.9  # [s] start delay, the first shift and the final stop of biped_walk


def measure(duration: float, out: Path) -> dict:
    page = os.sysconf("SC_PAGE_SIZE")
    samples: list[tuple[float, int]] = []

    def progress(t: float, _duration: float) -> None:
        with open("/proc/self/statm") as fh:
            samples.append((t, int(fh.read().split()[1]) * page))

    n_steps = max(1, math.floor((duration - REST) / STEP_PERIOD))
    scenario = load_scenario("biped_walk", [f"duration={duration}", f"gait.n_steps={n_steps}"])
    wall = time.perf_counter()
    with RerunRecorder(out / "recording.rrd") as rec:
        result = run_scenario(scenario, recorder=rec, progress=progress)
    wall = time.perf_counter() - wall
    write_run_dir(out, result, scenario, recording=out / "recording.rrd")
    ts = result.timeseries
    robot = load_robot("biped")
    sizes = {}
    for fraction in (0.1, 0.5, 1.0):  # the recording of the run's first 10 %, 50 %, 100 %
        seconds = round(fraction * duration, 6)
        n = int(np.searchsorted(ts["t"], seconds - 1e-9))
        nh = int(np.searchsorted(ts["horizon_t"], seconds - 1e-9))
        part = {k: v[:nh] if k.startswith("horizon_") else v[:n] for k, v in ts.items()}
        path = out / f"first_{fraction:g}.rrd"
        with RerunRecorder(path) as rec:
            record_run(
                rec, part, result.model, robot_bodies=robot.index.robot_bodies,
                foot_names=robot.foot_names, actuator_names=robot.index.actuator_names,
                scenario_text=scenario_to_toml(scenario),
            )  # fmt: skip
        sizes[seconds] = path.stat().st_size
    t, rss = (np.array(c) for c in zip(*samples, strict=True))
    err, tt = ts["opt_error"], ts["t"]
    sixth = duration / 6
    s = result.summary
    return {
        "duration": duration,
        "n_steps": n_steps,
        "status": s["status"],
        "reason": s.get("reason"),
        "ticks": len(tt),
        "expected_ticks": round(duration / scenario.sim.control_period),
        "solver_fallbacks": s["solver_fallbacks"],
        "ctrl_rejected": s["ctrl_rejected"],
        "wall_time": wall,
        "loop_wall_time": s["wall_time"],
        "rss_at_10s": int(rss[np.searchsorted(t, 10.0)]),
        "rss_max_after_10s": int(rss[t >= 10.0].max()),
        "recording_bytes": (out / "recording.rrd").stat().st_size,
        "recording_prefix_bytes": sizes,
        "opt_error_max": float(np.nanmax(err)),
        "opt_error_p99_first": float(np.nanpercentile(err[tt < sixth], 99)),
        "opt_error_p99_last": float(np.nanpercentile(err[tt >= duration - sixth], 99)),
    }


def check(r: dict) -> list[str]:
    """The failed checks (empty: every check holds)."""
    failed = []
    if r["status"] != "ok" or r["ticks"] != r["expected_ticks"]:
        failed.append(f"the walk did not finish: {r['status']} ({r['reason']})")
    if r["solver_fallbacks"] or r["ctrl_rejected"]:
        failed.append("solver fallbacks or rejected torques in a nominal walk")
    growth = r["rss_max_after_10s"] - r["rss_at_10s"]
    if growth > 20e6:
        failed.append(f"memory grew by {growth / 1e6:.1f} MB after the first 10 s (> 20 MB)")
    points = sorted(r["recording_prefix_bytes"].items())  # (seconds, bytes)
    rates = [(b1 - b0) / (s1 - s0) for (s0, b0), (s1, b1) in itertools.pairwise(points)]
    if max(rates) > 1.1 * min(rates):  # linear: the same bytes per second early and late
        failed.append(f"the recording does not grow linearly: {rates} B per simulated second")
    full = r["recording_prefix_bytes"][r["duration"]]
    if abs(r["recording_bytes"] - full) > 0.05 * full:  # the run's own adds the footsteps
        failed.append(f"the run's recording ({r['recording_bytes']} B) is not {full} B")
    if r["opt_error_max"] > 100.0:
        failed.append(f"opt_error reached {r['opt_error_max']:.3g} (> 100)")
    if r["opt_error_p99_last"] > 2.0 * r["opt_error_p99_first"] + 1.0:
        failed.append("opt_error drifts: the last sixth's p99 is over twice the first's")
    return failed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=120.0, help="[s] (default 120)")
    parser.add_argument("--out", type=Path, help="run directory to keep (default: a temporary one)")
    args = parser.parse_args()
    if args.duration < 20.0:
        parser.error("--duration must be ≥ 20 s (memory is compared after the first 10 s)")
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        result = measure(args.duration, out)
    failed = check(result)
    result["failed"] = failed
    print(json.dumps(result, indent=2))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
