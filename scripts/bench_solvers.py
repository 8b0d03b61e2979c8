#!/usr/bin/env python
"""Benchmark: time per public ``update()`` of each solver, against plain-numpy C/GMRES.

Every solver runs in closed loop on the RK4 plant (only ``update()`` is timed, after a warm-up
that compiles the kernels). The baseline is the same C/GMRES algorithm (forward-difference
GMRES, same N, same Krylov size) written as a user would in plain numpy: a per-stage Python
loop over numpy vectors. It runs in the same process, so the ratio does not depend on the
machine's speed of the day.

``--write-docs`` replaces the table of ``docs/performance.md`` (between its ``bench_solvers``
markers) with this run's, naming the command, the date, the CPU and the versions.

Usage:
    python scripts/bench_solvers.py [--json OUT.json] [--updates 2000] [--write-docs]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import numpy as np

from docgen import DOCS, provenance, table, write_section
from zmpwalk.models.seed_examples import three_link, vdp
from zmpwalk.models.swing_leg import TABLE_3, consistent_slack, swing_leg_model
from zmpwalk.ocp import compile_ocp
from zmpwalk.reproductions import rk4_hold
from zmpwalk.solvers import (
    CGMRES,
    HorizonSchedule,
    MultipleShootingCGMRES,
    MultipleShootingSweep,
)
from zmpwalk.solvers.rhgm import RHGM
from zmpwalk.solvers.sweep import BackwardSweep


class NumpyCGMRES:
    """C/GMRES for vdp in plain numpy, the way a user would write it (the baseline)."""

    name = "numpy-cgmres"

    def __init__(self, t_max: float, n_div: int, dt: float, kmax: int, zeta: float, h=1e-8):
        self.t_max, self.n, self.dt, self.kmax, self.zeta, self.h = t_max, n_div, dt, kmax, zeta, h
        self.U = np.zeros(n_div)
        self.Udot = np.zeros(n_div)
        self.first = True

    @staticmethod
    def f(x, u):
        return np.array([(1 - x[0] ** 2 - x[1] ** 2) * x[0] - x[1] + u, x[0]])

    @staticmethod
    def hx(x, u, lmd):
        return np.array(
            [
                2 * x[0] + lmd[0] * (1 - 3 * x[0] ** 2 - x[1] ** 2) + lmd[1],
                2 * x[1] + lmd[0] * (-2 * x[0] * x[1] - 1),
            ]
        )

    def residual(self, U, x, T):
        dtau = T / self.n
        X = [x]
        for i in range(self.n):
            X.append(X[i] + dtau * self.f(X[i], U[i]))
        lmd = 4.0 * X[-1]  # φ_x = 4 x
        F = np.empty(self.n)
        for i in range(self.n - 1, -1, -1):
            F[i] = 2 * U[i] + lmd[0]  # H_u with λ_{i+1}
            lmd = lmd + dtau * self.hx(X[i], U[i], lmd)
        return F

    def update(self, t, x):
        if self.first:
            self.U[:] = -0.5 * 4.0 * x[0]  # zero horizon: u = −φ_x1 / 2
            self.first = False
        h = self.h
        T0, T1 = min(self.t_max, t), min(self.t_max, t + h)
        x1 = x + h * self.f(x, self.U[0])
        F0 = self.residual(self.U, x, T0)
        F1 = self.residual(self.U, x1, T1)
        Fw = self.residual(self.U + h * self.Udot, x1, T1)
        r = -self.zeta * F0 - (F1 - F0) / h - (Fw - F1) / h
        beta = np.linalg.norm(r)
        V = np.zeros((self.kmax + 1, self.n))
        H = np.zeros((self.kmax + 1, self.kmax))
        V[0] = r / beta
        k_used = 0
        for k in range(self.kmax):
            w = (self.residual(self.U + h * V[k], x1, T1) - F1) / h
            for i in range(k + 1):
                H[i, k] = w @ V[i]
                w = w - H[i, k] * V[i]
            H[k + 1, k] = np.linalg.norm(w)
            k_used = k + 1
            if H[k + 1, k] < 1e-14:
                break
            V[k + 1] = w / H[k + 1, k]
        e1 = np.zeros(k_used + 1)
        e1[0] = beta
        y = np.linalg.lstsq(H[: k_used + 1, :k_used], e1, rcond=None)[0]
        self.Udot = self.Udot + V[:k_used].T @ y
        u = self.U[0]
        self.U = self.U + self.dt * self.Udot
        return np.array([u])


def time_updates(ocp, solver, x0, dt, n_updates, warmup=20):
    """Closed loop; returns per-update seconds (warm-up excluded)."""
    x = np.asarray(x0, dtype=float)
    times = []
    for k in range(n_updates + warmup):
        start = time.perf_counter()
        u = solver.update(k * dt, x)
        elapsed = time.perf_counter() - start
        if k >= warmup:
            times.append(elapsed)
        x = rk4_hold(ocp, x, u, dt)
    status = getattr(solver, "status", None)
    return np.asarray(times), status.name.lower() if status is not None else "n/a"


def stats(times):
    return {
        "median_us": float(np.median(times) * 1e6),
        "p99_us": float(np.percentile(times, 99) * 1e6),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="also write the results to this JSON file")
    parser.add_argument("--updates", type=int, default=2000, help="timed updates per solver")
    parser.add_argument(
        "--write-docs", action="store_true", help="write the table into docs/performance.md"
    )
    args = parser.parse_args(argv)
    if args.updates < 1:
        parser.error(f"--updates must be at least 1, got {args.updates}")

    vdp_ocp = compile_ocp(vdp())
    arm = compile_ocp(three_link())
    dt = 0.01
    x0 = [0.0, 2.0]
    rows = []
    # A trajectory that stays near the upright keeps every method finite on the 3-link.
    arm_x0 = [0.1, -0.05, 0.05, 0.0, 0.0, 0.0]
    grow = HorizonSchedule(0.5)
    arm_dt = 0.005
    # The seed's swing leg (Table 3): 2 ms, T_f = 0.1 s, 5 divisions, ζ = 450.
    legs = {
        kind: compile_ocp(swing_leg_model(nonlinear=kind == "nonlinear"))
        for kind in ("linear", "nonlinear")
    }
    leg_x0 = consistent_slack(TABLE_3["x0"])
    leg_dt = TABLE_3["dt"]

    def leg_solver(kind):
        return CGMRES(legs[kind], HorizonSchedule(TABLE_3["t_f"]), n_div=TABLE_3["n_div"],
                      dt=leg_dt, zeta=TABLE_3["zeta"], gmres_iterations=5)  # fmt: skip

    cases = [
        ("vdp", "cgmres", 10, lambda: CGMRES(vdp_ocp, grow, n_div=10, dt=dt, gmres_iterations=5)),
        ("vdp", "cgmres", 50, lambda: CGMRES(vdp_ocp, grow, n_div=50, dt=dt, gmres_iterations=5)),
        ("vdp", "numpy-cgmres", 10, lambda: NumpyCGMRES(0.5, 10, dt, 5, 1 / dt)),
        ("vdp", "numpy-cgmres", 50, lambda: NumpyCGMRES(0.5, 50, dt, 5, 1 / dt)),
        ("vdp", "sweep", 10, lambda: BackwardSweep(vdp_ocp, grow, n_div=10, dt=dt)),
        ("vdp", "sweep", 50, lambda: BackwardSweep(vdp_ocp, grow, n_div=50, dt=dt)),
        ("vdp", "rhgm", 50, lambda: RHGM(vdp_ocp, t_max=0.5, dt=dt, max_iterations=40)),
        ("three-link", "cgmres", 20,
         lambda: CGMRES(arm, grow, n_div=20, dt=arm_dt, gmres_iterations=10)),
        ("three-link", "sweep", 20,
         lambda: BackwardSweep(arm, HorizonSchedule(0.1), n_div=20, dt=arm_dt)),
        ("three-link", "rhgm", 100, lambda: RHGM(arm, t_max=0.5, dt=arm_dt, max_iterations=40)),
        # three-link-tuned's C/GMRES and sweep: multiple shooting, Δτ = dt, 5 held sub-steps
        ("three-link", "ms-cgmres", 100,
         lambda: MultipleShootingCGMRES(arm, HorizonSchedule(0.5, "fixed"), n_div=100,
                                        dt=arm_dt, substeps=5, gmres_iterations=10)),
        ("three-link", "ms-sweep", 100,
         lambda: MultipleShootingSweep(arm, HorizonSchedule(0.5, "fixed"), n_div=100,
                                       dt=arm_dt, substeps=5)),
        ("swing-leg linear", "cgmres", 5, lambda: leg_solver("linear")),
        ("swing-leg nonlinear", "cgmres", 5, lambda: leg_solver("nonlinear")),
    ]  # fmt: skip
    for problem, method, n_div, make in cases:
        if problem == "vdp":
            ocp, start, step = vdp_ocp, x0, dt
        elif problem == "three-link":
            ocp, start, step = arm, arm_x0, arm_dt
        else:
            ocp, start, step = legs[problem.split()[1]], leg_x0, leg_dt
        n = args.updates if method != "numpy-cgmres" else max(args.updates // 10, 100)
        if problem == "three-link":
            n = min(n, 400)  # 2 s of the arm: the horizon has grown to its maximum
        if problem.startswith("swing-leg"):
            n = min(480, args.updates)  # the seed's 1.0 s case: 500 updates at 2 ms (20 warm-up)
        times, status = time_updates(ocp, make(), start, step, n)
        rows.append(
            {"problem": problem, "method": method, "n_div": n_div, "updates": len(times),
             "final_status": status, **stats(times)}
        )  # fmt: skip
    for n_div in (10, 50):
        fast = next(
            r
            for r in rows
            if r["method"] == "cgmres" and r["problem"] == "vdp" and r["n_div"] == n_div
        )
        slow = next(r for r in rows if r["method"] == "numpy-cgmres" and r["n_div"] == n_div)
        fast["speedup_vs_numpy"] = slow["median_us"] / fast["median_us"]

    print(
        f"{'problem':<19} {'method':<13} {'N':>4} {'median µs':>10} {'p99 µs':>10} "
        f"{'× numpy':>8}  final status"
    )
    for r in rows:
        ratio = f"{r['speedup_vs_numpy']:.0f}×" if "speedup_vs_numpy" in r else ""
        print(
            f"{r['problem']:<19} {r['method']:<13} {r['n_div']:>4} {r['median_us']:>10.1f} "
            f"{r['p99_us']:>10.1f} {ratio:>8}  {r['final_status']}"
        )
    for r in rows:
        if r["problem"].startswith("swing-leg"):
            print(
                f"{r['problem']}: the chapter's 1.0 s case (500 updates) in "
                f"{500 * r['median_us'] / 1000:.1f} ms at the median (the chapter: 900 ms)"
            )
    if args.write_docs:
        command = f"python scripts/bench_solvers.py --updates {args.updates}"
        write_section(DOCS / "performance.md", "bench_solvers", provenance(command) + _docs(rows))
    result = {"machine": platform.platform(), "python": sys.version.split()[0], "rows": rows}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)
    return 0


_LABELS = {
    "cgmres": "C/GMRES",
    "numpy-cgmres": "C/GMRES in plain numpy (baseline)",
    "sweep": "backward sweep",
    "rhgm": "RHGM (≤ 40 iterations)",
    "ms-cgmres": "C/GMRES, multiple shooting",
    "ms-sweep": "sweep, multiple shooting",
}


def _docs(rows: list[dict]) -> str:
    """The Markdown table of docs/performance.md, and the swing leg's 1.0 s case."""
    body = table(
        ["problem", "method", "N", "updates", "median [µs]", "p99 [µs]", "vs. numpy", "status"],
        [
            [
                r["problem"],
                _LABELS[r["method"]],
                r["n_div"],
                r["updates"],
                f"{r['median_us']:.1f}",
                f"{r['p99_us']:.1f}",
                f"{r['speedup_vs_numpy']:.0f}×" if "speedup_vs_numpy" in r else "",
                r["final_status"],
            ]
            for r in rows
        ],
    )
    legs = [r for r in rows if r["problem"].startswith("swing-leg")]
    body += "\n" + "".join(
        f"- {r['problem']}: the chapter's 1.0 s case (500 updates at 2 ms) takes "
        f"{500 * r['median_us'] / 1000:.1f} ms at the median update.\n"
        for r in legs
    )
    return body


if __name__ == "__main__":
    sys.exit(main())
