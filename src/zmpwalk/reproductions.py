"""Model-only reproductions of the seed's examples (``zmpwalk reproduce CASE``).

Each case runs every receding-horizon method in closed loop on the continuous system, integrated
by RK4 (sub-steps ≤ 1 ms) under a zero-order hold of each input, and writes the run directory of
README: ``summary.json``, ``timeseries.npz`` (``<method>/{t,x,u,horizon,opt_error,
solver_time}``, one row per update, states and inputs in the seed's order), ``recording.rrd`` and
a PNG figure in the manner of the seed's Fig. 3 / Fig. 5.

Row k of a method describes the instant t[k]: the state there, the input the method computed
from it (applied over [t[k], t[k+1])), its horizon, residual and update time. The last row is
an update at the final time whose input is not applied.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zmpwalk.ocp import CompiledOcp, compile_ocp
from zmpwalk.recording import NullRecorder, Recorder
from zmpwalk.rundir import write_reproduction_dir
from zmpwalk.solvers import CGMRES, HorizonSchedule, SolverStatus
from zmpwalk.solvers.mscgmres import MultipleShootingCGMRES
from zmpwalk.solvers.mssweep import MultipleShootingSweep
from zmpwalk.solvers.rhgm import RHGM, fletcher_reeves
from zmpwalk.solvers.sweep import BackwardSweep

__all__ = ["CASES", "MethodRun", "closed_loop", "rk4_hold", "run_case"]


@dataclass(frozen=True)
class MethodRun:
    """One method's closed-loop run; arrays have one row per update."""

    method: str
    t: np.ndarray  # (K,)
    x: np.ndarray  # (K, nx)
    u: np.ndarray  # (K, nu)
    horizon: np.ndarray  # (K,)
    opt_error: np.ndarray  # (K,)
    solver_time: np.ndarray  # (K,) [s per update]
    diverged_at: float | None = None  # time of the first non-finite state or solution


def rk4_hold(ocp: CompiledOcp, x, u, dt: float, max_substep: float = 1e-3, p=None) -> np.ndarray:
    """Integrate ẋ = f(x, u) over dt with u held, by RK4 with sub-steps ≤ ``max_substep``."""
    n = max(1, math.ceil(dt / max_substep - 1e-9))
    h = dt / n
    x = np.asarray(x, dtype=float)
    for _ in range(n):
        k1 = ocp.dynamics(x, u, p)
        k2 = ocp.dynamics(x + 0.5 * h * k1, u, p)
        k3 = ocp.dynamics(x + 0.5 * h * k2, u, p)
        k4 = ocp.dynamics(x + h * k3, u, p)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def closed_loop(
    ocp: CompiledOcp,
    solver,
    x0,
    *,
    dt: float,
    t_final: float,
    plant_params=None,
    progress: Callable[[float], None] | None = None,
) -> MethodRun:
    """Run ``solver.update`` every ``dt`` on the RK4 plant from x0 over [0, t_final]."""
    n = round(t_final / dt)
    k_rows = n + 1
    t = np.arange(k_rows) * dt
    x = np.full((k_rows, ocp.nx), np.nan)
    u = np.full((k_rows, ocp.nu), np.nan)
    horizon = np.full(k_rows, np.nan)
    err = np.full(k_rows, np.nan)
    cost_time = np.full(k_rows, np.nan)
    x[0] = x0
    diverged_at = None
    for k in range(k_rows):
        start = time.perf_counter()
        uk = solver.update(t[k], x[k])
        cost_time[k] = time.perf_counter() - start
        u[k], horizon[k], err[k] = uk, solver.horizon_length, solver.opt_error
        if solver.status == SolverStatus.DIVERGED or not np.all(np.isfinite(uk)):
            diverged_at = float(t[k])
            break
        if k + 1 < k_rows:
            x[k + 1] = rk4_hold(ocp, x[k], uk, dt, p=plant_params)
            if not np.all(np.isfinite(x[k + 1])) or np.abs(x[k + 1]).max() > 1e6:
                diverged_at = float(t[k + 1])
                break
        if progress is not None and k % 50 == 0:
            progress(t[k])
    return MethodRun(solver.name, t, x, u, horizon, err, cost_time, diverged_at)


def _closed_loop_cost(ocp: CompiledOcp, run: MethodRun, p=None, max_substep: float = 1e-3) -> float:
    """Closed-loop cost J = ∫ L dt + φ(x(t_end)) of the inputs as the plant received them.

    Each logged input u[k] is held over [t[k], t[k+1]) (the last row's input is not applied), so
    the running cost is integrated along that held input with the plant's own RK4 sub-steps,
    the cost as one more state. A trapezoid over the logged samples would average u[k]² with
    u[k+1]² across an interval where only u[k] acted: on the gradient method's 50 ms holds that
    understates J by 0.2 %, enough to put it below the full-horizon optimum.
    """
    if run.diverged_at is not None:
        return math.inf

    def rate(x, u):  # (nx + 1,): ẋ and L
        return np.append(ocp.dynamics(x, u, p), ocp.stage_cost(x, u, p))

    running = 0.0
    for k in range(len(run.t) - 1):
        dt = run.t[k + 1] - run.t[k]
        n = max(1, math.ceil(dt / max_substep - 1e-9))
        h = dt / n
        y = np.append(run.x[k], 0.0)
        u = run.u[k]
        for _ in range(n):
            k1 = rate(y[:-1], u)
            k2 = rate(y[:-1] + 0.5 * h * k1[:-1], u)
            k3 = rate(y[:-1] + 0.5 * h * k2[:-1], u)
            k4 = rate(y[:-1] + h * k3[:-1], u)
            y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        running += y[-1]
    return float(running + ocp.terminal_cost(run.x[-1], p))


def _last_finite(x: np.ndarray) -> int:
    rows = np.flatnonzero(np.isfinite(x).all(axis=1))
    return int(rows[-1]) if rows.size else 0


def _method_summary(
    ocp: CompiledOcp,
    run: MethodRun,
    settings: Mapping,
    after: float,
    p=None,
    residual_kind: str | None = None,
):
    late = run.t >= after
    err = run.opt_error[late & np.isfinite(run.opt_error)]
    times = run.solver_time[np.isfinite(run.solver_time)]
    return {
        "closed_loop_cost": _closed_loop_cost(ocp, run, p),
        "residual_kind": residual_kind
        or (
            "transversality error |λ(t,T) − φ_x(x(t,T))| (eq. 2.6)"
            if run.method == "sweep"
            else "RMS of [H_u; C] over the horizon stages"
        ),
        f"max_residual_after_{after:g}s": float(err.max()) if err.size else None,
        "final_residual": float(run.opt_error[np.isfinite(run.opt_error)][-1])
        if np.isfinite(run.opt_error).any()
        else None,
        "final_state": [float(v) for v in run.x[_last_finite(run.x)]],
        "final_time": float(run.t[_last_finite(run.x)]),
        "diverged_at": run.diverged_at,
        "solver_time_median": float(np.median(times)) if times.size else None,
        "solver_time_p99": float(np.percentile(times, 99)) if times.size else None,
        "settings": dict(settings),
    }


def _timeseries(runs: list[MethodRun]) -> dict[str, np.ndarray]:
    out = {}
    for run in runs:
        for key in ("t", "x", "u", "horizon", "opt_error", "solver_time"):
            out[f"{run.method}/{key}"] = getattr(run, key)
    return out


def _record(recorder: Recorder, ocp: CompiledOcp, runs: list[MethodRun], case: str) -> None:
    names_x = list(ocp.definition.state_names)
    names_u = list(ocp.definition.input_names)
    for run in runs:
        ok = np.isfinite(run.x).all(axis=1) & np.isfinite(run.u).all(axis=1)
        t = run.t[ok]
        if not t.size:
            continue
        recorder.series(f"{case}/{run.method}/state", t, run.x[ok], names=names_x)
        recorder.series(f"{case}/{run.method}/input", t, run.u[ok], names=names_u)
        recorder.series(f"{case}/{run.method}/opt_error", t, np.nan_to_num(run.opt_error[ok]))
        recorder.series(f"{case}/{run.method}/horizon", t, np.nan_to_num(run.horizon[ok]))


METHOD_NAMES = {
    "rhgm": "RHGM",
    "cgmres": "C/GMRES",
    "sweep": "backward sweep",
    "gradient": "gradient method (offline, Fletcher–Reeves)",
    "preview": "constant-height method (LIPM preview)",
}
"""Legend names of the solver methods in the reproductions' figures."""


def clip_diverged(y: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``y`` with the samples outside [lo, hi] widened by half its span set to NaN: a
    diverged trace is cut where it leaves the axes instead of squashing the others."""
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    out = np.array(y, dtype=float)
    out[(out < lo - 0.5 * span) | (out > hi + 0.5 * span)] = np.nan
    return out


def _figure(
    path: Path,
    ocp: CompiledOcp,
    runs: list[MethodRun],
    title: str,
    labels: Mapping[str, str] | None = None,
) -> None:
    """States, inputs and residuals of every method against time.

    Args:
        labels: Axis label with its unit per state or input name (e.g. ``"θ1 [rad]"``); the
            bare name otherwise.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = ocp.definition
    labels = labels or {}
    panels = [*(("x", i, labels.get(n, n)) for i, n in enumerate(d.state_names))]
    panels += [*(("u", i, labels.get(n, n)) for i, n in enumerate(d.input_names))]
    panels += [("opt_error", 0, "optimality residual [–] (log)")]
    cols = 3
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.4 * cols, 2.7 * rows), squeeze=False)
    styles = {"gradient": "--", "rhgm": "-", "cgmres": "-", "sweep": "-."}
    # Axes are scaled to the runs that did not diverge, and a diverged trace is cut where it
    # leaves them (an x marks the cut), so a blow-up does not hide the rest.
    steady = [r for r in runs if r.diverged_at is None] or runs
    for ax, (key, i, label) in zip(axes.flat, panels, strict=False):

        def series(run: MethodRun, key=key, i=i) -> np.ndarray:
            data = getattr(run, key)
            return data[:, i] if data.ndim == 2 else data

        values = np.concatenate([series(r) for r in steady])
        values = values[np.isfinite(values) & ((values > 0) | (key != "opt_error"))]
        lo, hi = (values.min(), values.max()) if values.size else (np.nan, np.nan)
        for run in runs:
            y = series(run)
            name = METHOD_NAMES.get(run.method, run.method)
            if run.diverged_at is not None:
                name += f" (diverged at t = {run.diverged_at:.3f} s)"
                if values.size and key != "opt_error":
                    y = clip_diverged(y, lo, hi)
                elif values.size:  # residuals: cut three decades above the steady runs'
                    y = np.where(y > hi * 1e3, np.nan, y)
            (line,) = ax.plot(run.t, y, styles.get(run.method, "-"), label=name, lw=1.3)
            if run.diverged_at is not None:
                kept = np.flatnonzero(np.isfinite(y))
                if kept.size:
                    ax.plot(run.t[kept[-1]], y[kept[-1]], "x", color=line.get_color(), ms=8,
                            mew=2)  # fmt: skip
        if key == "opt_error":
            ax.set_yscale("log")
            if values.size:  # room above for the cut traces of diverged runs
                ax.set_ylim(lo / 3, hi * (1e3 if len(steady) < len(runs) else 3))
        elif values.size:
            pad = 0.08 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(label, fontsize=9)
        ax.set_xlabel("t [s]", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(panels) :]:
        ax.axis("off")
    handles, names = axes.flat[0].get_legend_handles_labels()
    if any(r.diverged_at is not None for r in runs):
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="k", marker="x", ls="none", ms=8, mew=2))
        names.append("diverged trace: cut where it leaves the axes")
    fig.legend(handles, names, loc="lower right", fontsize=9, frameon=False,
               bbox_to_anchor=(0.98, 0.04))  # fmt: skip
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- vdp


VDP_SETTINGS = {
    "t_final": 5.0,  # Table 1: simulation time
    "dt": 0.01,  # Table 1: RHGM dt (also used by C/GMRES and the sweep)
    "t_max": 0.5,  # Table 1: maximum terminal time, reached by T_{i+1} = T_i + dt
    "x0": (0.0, 2.0),
    "rhgm_iterations": 40,  # Table 1
    "cgmres_divisions": 10,  # issue: 10 divisions, 5 GMRES iterations
    "cgmres_gmres_iterations": 5,
    "sweep_divisions": 50,  # same grid as RHGM at T_max
    "gradient_dt": 0.05,  # Table 1: gradient method dt
    "gradient_iterations": 30,  # Table 1
    "gradient_substeps": 10,  # Euler sub-steps per held input (5 ms)
}


def vdp_solvers(ocp: CompiledOcp, s: Mapping = VDP_SETTINGS) -> list:
    """The three receding-horizon solvers with the vdp settings."""
    schedule = HorizonSchedule(s["t_max"], "linear")
    return [
        RHGM(ocp, t_max=s["t_max"], dt=s["dt"], max_iterations=s["rhgm_iterations"]),
        CGMRES(
            ocp,
            schedule,
            n_div=s["cgmres_divisions"],
            dt=s["dt"],
            gmres_iterations=s["cgmres_gmres_iterations"],
        ),
        BackwardSweep(ocp, schedule, n_div=s["sweep_divisions"], dt=s["dt"]),
    ]


def reproduce_vdp(out_dir: Path, recorder: Recorder) -> dict:
    """Seed §2.1 example (eq. 2.3-2.5, Table 1): RHGM, C/GMRES, sweep and the gradient method."""
    from zmpwalk.models.seed_examples import vdp

    s = VDP_SETTINGS
    ocp = compile_ocp(vdp())
    runs = [
        closed_loop(ocp, sol, s["x0"], dt=s["dt"], t_final=s["t_final"]) for sol in vdp_solvers(ocp)
    ]
    start = time.perf_counter()
    grad = fletcher_reeves(
        ocp,
        s["x0"],
        t_final=s["t_final"],
        dt=s["gradient_dt"],
        iterations=s["gradient_iterations"],
        substeps=s["gradient_substeps"],
    )
    grad_time = time.perf_counter() - start
    n = len(grad.u)
    tg = np.arange(n + 1) * s["gradient_dt"]
    xg = np.empty((n + 1, ocp.nx))
    xg[0] = s["x0"]
    for k in range(n):
        xg[k + 1] = rk4_hold(ocp, xg[k], grad.u[k], s["gradient_dt"])
    ug = np.vstack([grad.u, grad.u[-1:]])
    solver_time = np.zeros(n + 1)
    solver_time[0] = grad_time  # offline: the whole solve happens before t = 0
    gradient_run = MethodRun(
        "gradient",
        tg,
        xg,
        ug,
        s["t_final"] - tg,
        np.full(n + 1, grad.gradient_norm),
        solver_time,
    )
    runs.append(gradient_run)
    methods = {
        run.method: _method_summary(ocp, run, _settings_of(run.method, s), after=0.5)
        for run in runs
    }
    # Offline: one solve before t = 0, so a per-update median means nothing; report the total.
    methods["gradient"].update(
        solver_time_median=None, solver_time_p99=None, solver_time_total=grad_time
    )
    g_cost = methods["gradient"]["closed_loop_cost"]
    for m in methods.values():
        m["cost_relative_to_gradient"] = m["closed_loop_cost"] / g_cost - 1.0
    # The seed's "matched": RHGM's states against the gradient method's at its samples.
    rhgm = runs[0]
    match = float(np.abs(rhgm.x[:: round(s["gradient_dt"] / s["dt"])] - xg).max())
    residual_ok = all(
        (methods[m]["max_residual_after_0.5s"] or math.inf) < 1e-2
        for m in ("rhgm", "cgmres", "sweep")
    )
    cost_ok = all(
        abs(methods[m]["cost_relative_to_gradient"]) < 0.04 for m in ("rhgm", "cgmres", "sweep")
    )
    summary = {
        "case": "vdp",
        "passed": bool(residual_ok and cost_ok and match < 0.2),
        "headline": (
            f"closed-loop cost: gradient {g_cost:.4f}, "
            + ", ".join(
                f"{m} {methods[m]['closed_loop_cost']:.4f}" for m in ("rhgm", "cgmres", "sweep")
            )
            + f"; max |x_rhgm − x_gradient| = {match:.3f}"
        ),
        "rhgm_vs_gradient_max_state_difference": match,
        "gradient_iterations": grad.iterations,
        "methods": methods,
    }
    title = ("van der Pol oscillator (chapter eq. 2.3-2.5, Table 1, Fig. 3): RHGM vs C/GMRES vs "
             "backward sweep vs the gradient method")  # fmt: skip
    labels = {"x1": "x1 [–]", "x2": "x2 [–]", "u": "u [–]"}
    _write(out_dir, recorder, ocp, runs, "vdp", summary, title, labels=labels)
    return summary


def _settings_of(method: str, s: Mapping) -> dict:
    return {
        k: v
        for k, v in s.items()
        if not any(k.startswith(o) for o in ("rhgm", "cgmres", "sweep", "gradient"))
        or k.startswith(method)
    }


def _write(out_dir, recorder, ocp, runs, case, summary, title, figure=None, labels=None) -> None:
    """Recording, PNG and run directory of one case; ``figure(path)`` replaces the generic
    state/input/residual figure when a case draws its own."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _record(recorder, ocp, runs, case)
    recorder.text(f"{case}/summary", summary["headline"])
    path = out_dir / f"{case}.png"
    if figure is None:
        _figure(path, ocp, runs, title, labels)
    else:
        figure(path)
    summary["figure"] = path.name
    write_reproduction_dir(out_dir, summary, _timeseries(runs))


# ----------------------------------------------------------------------------- three-link


THREE_LINK_LABELS = {
    "theta1": "θ1 [rad] (from the upward vertical)",
    "theta2": "θ2 [rad] (relative to link 1)",
    "theta3": "θ3 [rad] (relative to link 2)",
    "dtheta1": "dθ1/dt [rad/s]",
    "dtheta2": "dθ2/dt [rad/s]",
    "dtheta3": "dθ3/dt [rad/s]",
    "u1": "u1: joint 1 torque [N·m]",
    "u2": "u2: joint 2 torque [N·m]",
    "u3": "u3: joint 3 torque [N·m]",
}

THREE_LINK_SETTINGS = {
    "t_final": 2.5,  # Table 2
    "dt": 0.005,  # Table 2
    "t_max": 0.5,  # Table 2, reached by T_{i+1} = T_i + dt
    "x0": (-1.57, 0.0, 0.0, 0.0, 0.0, 0.0),  # Table 2: arm horizontal
    "rhgm_iterations": 40,  # Table 2
    # The upright's closed loop has a −430 1/s mode (light distal link, cheap R): inputs must be
    # optimised as held for dt (sampled-data stages, 1 ms Euler sub-steps), and plain steepest
    # descent is too badly conditioned (~1e6) with S_f × 50 to converge in 40 steps, so RHGM
    # descends in the Gauss–Newton metric (a documented extension, solvers/rhgm.py).
    "rhgm_substeps": 5,
    "rhgm_metric": "gauss-newton",
    "cgmres_divisions": 20,
    "cgmres_gmres_iterations": 10,
    "sweep_divisions": 50,
}

# C/GMRES and the sweep on three-link-tuned: their multiple-shooting forms (solvers/mscgmres.py,
# solvers/mssweep.py). These replace the cgmres_*/sweep_* keys above for the tuned case only;
# the printed case keeps the single-shooting methods on the seed's growing horizon, as before.
THREE_LINK_TUNED_CGMRES = {
    "cgmres_variant": "multiple-shooting C/GMRES, closed-loop condensing (solvers/mscgmres.py)",
    # Deviation from Table 2 (horizon T_{i+1} = T_i + dt): T = T_max = 0.5 s from t = 0. The
    # −430 1/s mode needs stages of exactly dt with the input held (sampled data, Δτ = dt),
    # and the initialisation converges that full horizon at t = 0. Growing it as Table 2 does,
    # one held stage appended per update from N = 1, was measured: at T of a few dt a new stage
    # changes the solution by O(1) (RMS F 3e4 at the third update) and the loop diverges at
    # 65 ms; continuation alone cannot follow that.
    "cgmres_horizon": "fixed 0.5 s from t = 0 (deviation: Table 2 grows T by dt per step)",
    "cgmres_divisions": 100,  # Δτ = T/N = dt
    "cgmres_substeps": 5,  # 1 ms Euler sub-steps per held input, as RHGM
    "cgmres_gmres_iterations": 10,
    "cgmres_zeta": 200.0,  # 1/dt, the default of both C/GMRES
    # Each difference spans one stage, so a larger step than single shooting's 1e-8 is safe;
    # measured max RMS F after 0.5 s: 0.17 at 1e-8 (round-off), 2.1e-3 at 1e-6, 1.6e-3 at 1e-4.
    "cgmres_fd_step": 1e-6,
    # RMS F at the scale of this problem (‖F_U‖ ≈ 5.7e5): 1e-5 is an input error of ~1e-10;
    # the Gauss–Newton line search stalls near 8e-6 in float64.
    "cgmres_init": "Gauss–Newton on the full horizon at t = 0 (Armijo on J), to RMS F ≤ 1e-5",
    "cgmres_init_tol": 1e-5,
    # The sweep on three-link-tuned: the multiple-shooting (Riccati) form (solvers/mssweep.py),
    # on the same grid, horizon (the same deviation, for the same reasons) and initialisation.
    "sweep_variant": "backward sweep in multiple-shooting (Riccati) form (solvers/mssweep.py)",
    "sweep_horizon": "fixed 0.5 s from t = 0 (deviation: Table 2 grows T by dt per step)",
    "sweep_divisions": 100,  # Δτ = T/N = dt
    "sweep_substeps": 5,
    "sweep_zeta": 200.0,  # 1/dt (the seed's ζ = 450 is Table 3's, for the swing leg)
    "sweep_fd_step": 1e-7,  # stage Jacobians by forward differences
    "sweep_init": "Gauss–Newton on the full horizon at t = 0 (Armijo on J), to RMS F ≤ 1e-5",
    "sweep_init_tol": 1e-5,
}

# Why the single-shooting backward sweep cannot hold this problem at T = 0.5 s (reported in
# summary.json when it diverges; three-link-tuned runs the multiple-shooting sweep instead).
SWEEP_LIMITATION = (
    "The sweep integrates the Euler–Lagrange system forward in τ from (x, λ(t)); the upright's "
    "−430 1/s closed-loop mode appears in it as a +430 1/s mode, so the transversality error "
    "and the sensitivities amplify by ~e^215 over T = 0.5 s: no finite-precision λ(t) can be "
    "continued, and the method diverges within the first updates. The multiple-shooting form "
    "(solvers/mssweep.py: states and co-states per stage, λ̇ = S ẋ + c swept backward, the "
    "state propagated in closed loop) does not have this march; three-link-tuned uses it."
)

# Why single-shooting C/GMRES does not reach the upright here (reported in summary.json when
# the C/GMRES run fails; the tuned case runs the multiple-shooting variant instead).
CGMRES_LIMITATION = (
    "Single shooting, measured (S_f × 50) at the converged T = 0.5 s solution from the "
    "horizontal arm "
    "(N = 100, 5 sub-steps): F = H_u is so sensitive to the state that the continuation's "
    "right-hand side ‖F_x ẋ‖ is 3.5e8 while the true U̇ is 2.2e2 (‖F_U‖ = 5.7e5, condition "
    "2e7); forward differences are accurate to ~1e-5 relative at best, so U̇ comes out wrong "
    "by 1e3-3e4 (any step 1e-6..1e-11, 5-40 Krylov iterations, Gauss–Newton preconditioned "
    "or not) and the loop diverges at the second update. On the seed's growing horizon with "
    "Δτ = T(t)/N < dt the optimised inputs are not the held ones and the −430 1/s mode makes "
    "the sampled loop unstable (divergence at ~15-35 ms)."
)


def reproduce_three_link(out_dir: Path, recorder: Recorder, *, terminal_scale: float = 1.0) -> dict:
    """Seed §2.1 A (eq. 2.7-2.8, Table 2); ``terminal_scale`` multiplies S_f (tuned: 50)."""
    from zmpwalk.models.seed_examples import three_link

    tuned = terminal_scale != 1.0
    s = {**THREE_LINK_SETTINGS, **THREE_LINK_TUNED_CGMRES} if tuned else THREE_LINK_SETTINGS
    ocp = compile_ocp(three_link())
    p = ocp.default_params.copy()
    p[6:12] *= terminal_scale

    def provider(times, p=p):
        return np.tile(p, (len(times), 1))

    schedule = HorizonSchedule(s["t_max"], "linear")
    solvers = [
        RHGM(
            ocp,
            t_max=s["t_max"],
            dt=s["dt"],
            max_iterations=s["rhgm_iterations"],
            params=provider,
            substeps=s["rhgm_substeps"],
            metric=s["rhgm_metric"],
        ),
        MultipleShootingCGMRES(
            ocp,
            HorizonSchedule(s["t_max"], "fixed"),
            n_div=s["cgmres_divisions"],
            dt=s["dt"],
            zeta=s["cgmres_zeta"],
            gmres_iterations=s["cgmres_gmres_iterations"],
            h=s["cgmres_fd_step"],
            substeps=s["cgmres_substeps"],
            params=provider,
            init_tol=s["cgmres_init_tol"],
        )
        if tuned
        else CGMRES(
            ocp,
            schedule,
            n_div=s["cgmres_divisions"],
            dt=s["dt"],
            gmres_iterations=s["cgmres_gmres_iterations"],
            params=provider,
        ),
        MultipleShootingSweep(
            ocp,
            HorizonSchedule(s["t_max"], "fixed"),
            n_div=s["sweep_divisions"],
            dt=s["dt"],
            zeta=s["sweep_zeta"],
            h=s["sweep_fd_step"],
            substeps=s["sweep_substeps"],
            params=provider,
            init_tol=s["sweep_init_tol"],
        )
        if tuned
        else BackwardSweep(ocp, schedule, n_div=s["sweep_divisions"], dt=s["dt"], params=provider),
    ]
    runs = [closed_loop(ocp, sol, s["x0"], dt=s["dt"], t_final=s["t_final"]) for sol in solvers]
    kinds = (
        {"sweep": "RMS of H_u over the horizon stages (multiple-shooting sweep)"} if tuned else {}
    )
    methods = {
        run.method: _method_summary(
            ocp,
            run,
            _settings_of(run.method, s),
            after=0.5,
            p=p,
            residual_kind=kinds.get(run.method),
        )
        for run in runs
    }
    for run in runs:
        xf = run.x[-1]
        methods[run.method]["reached_upright"] = bool(
            run.diverged_at is None
            and np.abs(xf[:3]).max() <= 0.02
            and np.abs(xf[3:]).max() <= 0.05
        )
    if methods["sweep"]["diverged_at"] is not None:
        methods["sweep"]["why_not"] = SWEEP_LIMITATION
    if not methods["cgmres"]["reached_upright"]:
        methods["cgmres"]["why_not"] = CGMRES_LIMITATION
    if tuned:  # the multiple-shooting initialisations and their last shooting gaps
        for name, ms in (("cgmres", solvers[1]), ("sweep", solvers[2])):
            methods[name].update(
                init_residual=ms.init_residual,
                init_iterations=ms.init_iterations_used,
                final_state_equation_residual=ms.state_residual,
                final_costate_equation_residual=ms.costate_residual,
            )
        methods["sweep"]["final_transversality_error"] = solvers[2].transversality_error
    case = "three-link" if terminal_scale == 1.0 else "three-link-tuned"
    summary = {
        "case": case,
        "terminal_weight_scale": terminal_scale,
        "deviation_from_table_2": (
            f"S_f × {terminal_scale:g}; C/GMRES and sweep: horizon fixed at T_max from t = 0 "
            "(see their settings)"
            if tuned
            else "none"
        ),
        # As printed, the seed's claim (the arm reaches the singular upright) is what is tested;
        # the case passes when every method ran without diverging.
        "passed": bool(
            all(m["reached_upright"] for m in methods.values())
            if tuned
            else all(m["diverged_at"] is None for m in methods.values())
        ),
        "headline": "; ".join(
            f"{m}: final θ = {np.round(methods[m]['final_state'][:3], 3).tolist()}, "
            f"upright {'yes' if methods[m]['reached_upright'] else 'no'}"
            for m in methods
        ),
        "methods": methods,
    }
    _write(
        out_dir,
        recorder,
        ocp,
        runs,
        case,
        summary,
        "vertical 3-link arm swinging up (chapter §2.1 A, Table 2"
        + (f" with S_f × {terminal_scale:g})" if tuned else " as printed)")
        + ": RHGM vs C/GMRES vs backward sweep",
        labels=THREE_LINK_LABELS,
    )
    return summary


# ----------------------------------------------------------------------------- registry


CASES: Mapping[str, str] = {
    "vdp": "seed §2.1, eq. 2.3-2.5, Table 1: RHGM, C/GMRES and sweep against the gradient method",
    "three-link": "seed §2.1 A, Table 2 as printed: vertical 3-link arm from horizontal",
    "three-link-tuned": "Table 2 with S_f × 50 (stated deviation): swing-up to the upright",
    "point-mass": "seed §3.3-3.4.1, Fig. 9: 3D point mass, the ZMP crosses one 0.22 × 0.12 m sole",
    "swing-leg": "seed §4, Table 3 as printed: linear and nonlinear swing leg with slack (Fig. 14)",
    "swing-leg-tuned": "Table 3 with R(u_θ2)=1, ẋ_f=0, d_f=√h_f, T_f=0.5 s, 10 divisions",
    "pseudo-zmp": "seed eq. 3.3-3.4: constant-height method vs RHC (ankle torque, CoG)",
    "biped-zmp": "seed §3.4.1: 3D point mass, 6 steps, the ZMP sole to sole; ZMP sway per step",
    "trot-zmp": "seed §3.4.2, Fig. 11: point-foot trot, the ZMP along the diagonal segments",
}

_RUNNERS: Mapping[str, Callable[[Path, Recorder], dict]] = {
    "vdp": reproduce_vdp,
    "three-link": reproduce_three_link,
    "three-link-tuned": lambda out, rec: reproduce_three_link(out, rec, terminal_scale=50.0),
    # Legged cases live in zmpwalk.legged_reproductions, imported only when run.
    "point-mass": lambda out, rec: _legged("reproduce_point_mass")(out, rec),
    "swing-leg": lambda out, rec: _legged("reproduce_swing_leg")(out, rec),
    "swing-leg-tuned": lambda out, rec: _legged("reproduce_swing_leg_tuned")(out, rec),
    "pseudo-zmp": lambda out, rec: _legged("reproduce_pseudo_zmp")(out, rec),
    "biped-zmp": lambda out, rec: _legged("reproduce_biped_zmp")(out, rec),
    "trot-zmp": lambda out, rec: _legged("reproduce_trot_zmp")(out, rec),
}


def _legged(runner: str) -> Callable[[Path, Recorder], dict]:
    import importlib

    return getattr(importlib.import_module("zmpwalk.legged_reproductions"), runner)


def run_case(name: str, out_dir: Path, record: bool = True) -> dict:
    """Run one reproduction and write its run directory. Returns the summary."""
    from zmpwalk.errors import UsageError

    if name not in _RUNNERS:
        raise UsageError(f"unknown reproduction case {name!r}; expected one of {sorted(CASES)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if record:
        from zmpwalk.recording import RerunRecorder

        recorder: Recorder = RerunRecorder(out_dir / "recording.rrd", recording_name=name)
    else:
        recorder = NullRecorder()
    with recorder:
        return _RUNNERS[name](out_dir, recorder)
