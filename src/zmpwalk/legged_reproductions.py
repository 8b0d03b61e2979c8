"""Model-only reproductions of the seed's Sections 3-4: ZMP as an input, swing legs with slack.

Cases (registered in :mod:`zmpwalk.reproductions`):

- ``point-mass`` (Fig. 9): 3D point mass; the CoG moves from rest above an initial point of one
  0.22 × 0.12 m sole to rest above a terminal point, the ZMP target u_f(u_zmp) ramps between
  them along the horizon (stage parameters), the support-box penalty keeps it in the sole.
- ``swing-leg`` (Table 3 as printed, Fig. 14): linear and nonlinear swing leg, 1.0 s, Δt 2 ms,
  T_f 0.1 s, 5 divisions, ζ = 450, d0 = √h0; the solver settings Table 3 does not fix (horizon
  schedule, GMRES iterations, RHGM metric, Baumgarte gains) are listed at SWING_LEG_SETTINGS.
- ``swing-leg-tuned``: nonlinear case with R(u_θ2) = 1, ẋ_f = 0, d_f = √h_f, T_f = 0.5 s,
  10 divisions (docs/method.md §7: Table 3 contradicts itself).

Methods: ``cgmres`` and ``sweep`` solve the constrained problems with multipliers. ``rhgm``
refuses constraints, so it solves the equivalent unconstrained problem of
:mod:`zmpwalk.models.elimination` (u_zmp = x − z u_x / u_z, u_slack from the slack constraint,
u_z shifted by g so its zero start is regular); its logged inputs are the full inputs recomputed
from (x, ũ), in the seed's order. Its residual is the RMS of the reduced H_u.

Each run is checked for: the ZMP recomputed from the logged velocities, x − z ẍ / (z̈ + g) with
ẍ, z̈ forward-differenced over each hold interval, against u_zmp; and for the legs the foot height
(≥ −1 mm), |h − d²| (≤ 1e-3) and the optimality residual (≤ 1e-2).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from zmpwalk.models.elimination import Elimination, eliminate_inputs
from zmpwalk.models.point_mass import GRAVITY, SPATIAL_PARAMS, point_mass_3d
from zmpwalk.models.swing_leg import (
    TABLE_3,
    SwingLeg,
    consistent_slack,
    foot_heights,
    params_layout,
    swing_leg_model,
)
from zmpwalk.ocp import CompiledOcp, compile_ocp
from zmpwalk.recording import Recorder
from zmpwalk.reproductions import (
    METHOD_NAMES,
    MethodRun,
    _record,
    _timeseries,
    _write,
    clip_diverged,
    closed_loop,
)
from zmpwalk.rundir import write_reproduction_dir
from zmpwalk.solvers import CGMRES, HorizonSchedule
from zmpwalk.solvers.rhgm import RHGM
from zmpwalk.solvers.sweep import BackwardSweep

__all__ = [
    "reproduce_point_mass",
    "reproduce_swing_leg",
    "reproduce_swing_leg_tuned",
    "zmp_from_velocities",
]

ZMP_TOL = 1e-3  # [m] acceptance tolerance
FOOT_TOL = -1e-3  # [m]
SLACK_TOL = 1e-3  # [m]
RESIDUAL_TOL = 1e-2


def zmp_from_velocities(
    run: MethodRun, ix: int, iz: int, ivx: int, ivz: int, dt: float, central: bool = False
):
    """x − z ẍ/(z̈ + g) with ẍ, z̈ differenced from the logged velocities.

    Forward (default, rows 0..K−2): the plant holds u_k over [t_k, t_{k+1}], so the CoG's
    acceleration there is constant and (v_{k+1} − v_k)/Δt is exactly the held (u_x, u_z − g):
    row k is compared like with like. Central (rows 1..K−2, reported for comparison only)
    averages the inputs of two hold intervals and so differs by O(Δu).
    """
    x = run.x
    if central:
        ddx = (x[2:, ivx] - x[:-2, ivx]) / (2 * dt)
        ddz = (x[2:, ivz] - x[:-2, ivz]) / (2 * dt)
        return x[1:-1, ix] - x[1:-1, iz] * ddx / (ddz + GRAVITY)
    ddx = np.diff(x[:, ivx]) / dt
    ddz = np.diff(x[:, ivz]) / dt
    return x[:-1, ix] - x[:-1, iz] * ddx / (ddz + GRAVITY)


def _run_methods(
    ocp: CompiledOcp,
    elim: Elimination,
    x0,
    *,
    dt: float,
    t_final: float,
    t_max: float,
    n_div: int,
    zeta: float,
    params: Callable[[np.ndarray], np.ndarray],
    schedule: tuple = ("linear", 1.0, 0.0),
    gmres_iterations: int = 5,
    init_continuation_steps: int = 1,
    rhgm_iterations: int = 40,
    rhgm_metric: str = "euclidean",
    rhgm_substeps: int = 1,
    rhgm_tol: float = 1e-3,
    sweep_newton_steps: int = 0,
    methods: Sequence[str] = ("cgmres", "sweep", "rhgm"),
) -> list[MethodRun]:
    """cgmres and sweep on the constrained model, rhgm on the reduced one (inputs expanded)."""
    kind, rate, *t0 = schedule  # (growth, rate, start time of the growth)
    schedule = HorizonSchedule(t_max, kind, rate=rate, t0=t0[0] if t0 else 0.0)
    runs = []
    if "cgmres" in methods:
        solver = CGMRES(
            ocp, schedule, n_div=n_div, dt=dt, zeta=zeta, params=params,
            gmres_iterations=gmres_iterations,
            init_continuation_steps=init_continuation_steps,
        )  # fmt: skip
        runs.append(closed_loop(ocp, solver, x0, dt=dt, t_final=t_final))
    if "sweep" in methods:
        solver = BackwardSweep(ocp, schedule, n_div=n_div, dt=dt, zeta=zeta, params=params,
                               newton_steps=sweep_newton_steps)  # fmt: skip
        runs.append(closed_loop(ocp, solver, x0, dt=dt, t_final=t_final))
    if "rhgm" not in methods:
        return runs
    reduced = compile_ocp(elim.reduced)
    red = closed_loop(
        reduced,
        RHGM(
            reduced,
            t_max=t_max,
            dt=dt,
            max_iterations=rhgm_iterations,
            params=params,
            metric=rhgm_metric,
            substeps=rhgm_substeps,
            tol=rhgm_tol,
            horizon=schedule,
        ),
        x0,
        dt=dt,
        t_final=t_final,
    )
    p_t = params(red.t)
    u_full = np.full((len(red.t), ocp.nu), np.nan)
    for k in range(len(red.t)):
        if np.isfinite(red.u[k]).all():
            u_full[k] = elim.full_input(red.x[k], red.u[k], p_t[k])
    runs.append(
        MethodRun("rhgm", red.t, red.x, u_full, red.horizon, red.opt_error, red.solver_time,
                  red.diverged_at)
    )  # fmt: skip
    return runs


def _stats(run: MethodRun, dt: float, *, zmp_cols, legs: Sequence[SwingLeg] | None = None):
    """Per-run acceptance numbers (see the module docstring)."""
    ok = np.isfinite(run.x).all(axis=1)
    out = {"diverged_at": run.diverged_at, "final_state": run.x[ok][-1].tolist()}
    zmp_errors = []
    for ix, iz, ivx, ivz, iu in zmp_cols:
        est = zmp_from_velocities(run, ix, iz, ivx, ivz, dt)
        zmp_errors.append(np.nanmax(np.abs(est - run.u[:-1, iu])))
    out["zmp_fd_error_max"] = float(max(zmp_errors))
    out["zmp_central_difference_error_max"] = float(
        max(
            np.nanmax(
                np.abs(zmp_from_velocities(run, *c[:4], dt, central=True) - run.u[1:-1, c[4]])
            )
            for c in zmp_cols
        )
    )
    err = run.opt_error[np.isfinite(run.opt_error)]
    out["residual_max"] = float(err.max()) if err.size else math.nan
    out["residual_median"] = float(np.median(err)) if err.size else math.nan
    times = run.solver_time[np.isfinite(run.solver_time)]
    out["solver_time_median"] = float(np.median(times))
    out["solver_time_p99"] = float(np.percentile(times, 99))
    checks = {"zmp_fd_error_max": (out["zmp_fd_error_max"], ZMP_TOL, "<=")}
    if legs is not None:
        h = foot_heights(run.x[ok], legs)
        nl = len(legs)
        d = run.x[ok][:, 4 + 4 * nl :: 2]
        out["foot_height_min"] = float(h.min())
        out["slack_error_max"] = float(np.abs(h - d**2).max())
        checks["foot_height_min"] = (out["foot_height_min"], FOOT_TOL, ">=")
        checks["slack_error_max"] = (out["slack_error_max"], SLACK_TOL, "<=")
        checks["residual_max"] = (out["residual_max"], RESIDUAL_TOL, "<=")
    out["criteria"] = {
        k: {"value": v, "threshold": thr, "passed": bool(v <= thr if op == "<=" else v >= thr)}
        for k, (v, thr, op) in checks.items()
    }
    out["passed"] = run.diverged_at is None and all(c["passed"] for c in out["criteria"].values())
    return out


# ----------------------------------------------------------------------------- swing leg

LEG_ZMP_COLS = ((0, 1, 4, 5, 2),)  # x, z, ẋ, ż, u_zmp indices of the one-leg model


def _constant(p):
    return lambda times: np.tile(p, (len(times), 1))


def _leg_case(
    nonlinear: bool,
    tuned: bool,
    settings: Mapping,
    methods: Sequence[str] = ("cgmres", "sweep", "rhgm"),
) -> tuple[list[MethodRun], dict]:
    d = swing_leg_model(nonlinear=nonlinear)
    ocp = compile_ocp(d)
    elim = eliminate_inputs(d, ["u_zmp", "u_slack"], offsets={"u_z": GRAVITY})
    x0 = consistent_slack(TABLE_3["x0"])  # d0 = √h0 = 0.3624 (Table 3 prints 0.36)
    p = ocp.default_params.copy()
    lay = params_layout((SwingLeg(),))
    if tuned:
        xf = np.array(TABLE_3["xf"], dtype=float)
        xf[4] = 0.0  # ẋ_f = 0
        xf[8] = math.sqrt(foot_heights(xf)[0, 0])  # d_f = √h_f
        p[lay["xf"]] = xf
        p[lay["r"].start + 4] = 1.0  # R(u_θ2) = 1
    s = settings
    runs = []
    for method in methods:
        # Baumgarte stabilisation S̈ + 2ω Ṡ + ω² S = 0 per method (ω = 0: the seed's S̈ = 0).
        omega = s.get("baumgarte_omega", {}).get(method, 0.0)
        pm = p.copy()
        pm[lay["baumgarte"]] = (omega**2, 2.0 * omega)
        runs += _run_methods(
            ocp, elim, x0, dt=s["dt"], t_final=s["t_final"], t_max=s["t_max"],
            n_div=s.get("n_div_by_method", {}).get(method, s["n_div"]),
            zeta=s.get("zeta_by_method", {}).get(method, s["zeta"]),
            params=_constant(pm),
            schedule=s.get("growth", {}).get(method, ("linear", 1.0, 0.0)),
            gmres_iterations=s.get("gmres_iterations", 5),
            init_continuation_steps=s.get("init_continuation_steps", 1),
            rhgm_iterations=s.get("rhgm_iterations", 40),
            rhgm_metric=s.get("rhgm_metric", "euclidean"),
            rhgm_substeps=s.get("rhgm_substeps", 1),
            sweep_newton_steps=s.get("sweep_newton_steps", 0), methods=(method,),
        )  # fmt: skip
    stats = {r.method: _stats(r, s["dt"], zmp_cols=LEG_ZMP_COLS, legs=(SwingLeg(),)) for r in runs}
    xf = p[lay["xf"]]
    for r in runs:
        final = np.asarray(stats[r.method]["final_state"])
        stats[r.method]["final_pose_error"] = float(np.abs(final[:4] - xf[:4]).max())
        if tuned:
            v = stats[r.method]["final_pose_error"]
            stats[r.method]["criteria"]["final_pose_error"] = {
                "value": v, "threshold": 0.1, "passed": bool(v <= 0.1)
            }  # fmt: skip
            stats[r.method]["passed"] &= v <= 0.1
        # Convergence: first time after which |[x, z, θ1, θ2] − x_f| stays ≤ 0.05.
        err = np.abs(r.x[:, :4] - xf[:4]).max(axis=1)
        bad = np.flatnonzero(~(err <= 0.05))
        stats[r.method]["settle_time_0.05"] = (
            None
            if bad.size and bad[-1] == len(err) - 1
            else float(r.t[bad[-1] + 1 if bad.size else 0])
        )
        stats[r.method]["pose_error_integral"] = float(
            np.trapezoid(err[np.isfinite(err)], r.t[np.isfinite(err)])
        )
    return runs, {"x_f": xf.tolist(), "x0": x0.tolist(), "methods": stats}


# Solver settings that Table 3 does not fix (the printed model, weights, T_f, N, ζ, Δt are kept;
# measurements in docs/legged_models.md):
# - C/GMRES: 20 GMRES iterations (5 left C = 0 off by 3.6 mm of ZMP: the Krylov error) and the
#   horizon at T_f from the start, converged by Newton–GMRES with a 5-step horizon continuation
#   (growing linearly from 0, the continuation lags the growth: residual 0.024 at T = 0.034 s);
#   Baumgarte ω = 20 1/s on the slack (S̈ + 2ω Ṡ + ω² S = 0, 50 ms, half of T_f): S̈ = 0 alone let
#   |h − d²| drift to 1.9e-3.
# - Sweep: the horizon grows as T_f (1 − e^{−10 t}) (smooth Ṫ, Ṫ(0) = 1 like the linear growth;
#   the kink of Ṫ at T = T_f of the linear growth set the residual peak 0.070 → 0.024), and up to
#   3 Newton corrections of λ(t) per update while ‖F‖ > 1e-3 (solvers/sweep.py): the exact
#   discrete sweep alone brings the residual to 9.0e-3 (it was 2.4e-2 with backward Euler on the
#   continuous Riccati equations), the corrections to 1.0e-3 (tuned: 1.22e-2 → 1.0e-3).
# - RHGM: the Gauss–Newton metric (40 steepest-descent steps per update left the nonlinear leg's
#   residual at 1.7; this metric: 1e-3).
SWING_LEG_SETTINGS = {
    "t_final": TABLE_3["t_final"],
    "dt": TABLE_3["dt"],
    "t_max": TABLE_3["t_f"],
    "n_div": TABLE_3["n_div"],
    "zeta": TABLE_3["zeta"],
    "gmres_iterations": 20,
    "init_continuation_steps": 5,
    "growth": {"cgmres": ("fixed", 1.0), "sweep": ("exponential", 10.0), "rhgm": ("linear", 1.0)},
    "rhgm_metric": "gauss-newton",
    "baumgarte_omega": {"cgmres": 20.0},
    "sweep_newton_steps": 3,
}
# Tuned (T_f = 0.5 s over 10 divisions): C/GMRES starts at T = 0.1 s (Newton–GMRES) and grows
# linearly to 0.5 s (from the start at 0.5 s θ2 ends 0.126 from x_f; growing from 0, the residual
# peaks at 0.020 at T = 0.04 s). The sweep: 50 divisions (Δτ = 10 ms; with 10 its transversality
# error exceeds 1e-2 on ~400 ticks: the forward Euler march over 50 ms steps), the horizon
# T_f (1 − e^{−2t}) (Ṫ(0) = 1; rate 4: residual 0.037 at start-up, rate 1.5: residual 8e-3 but
# x ends 0.111 from x_f) and Baumgarte ω = 2 1/s (ω = 5 raised its residual to 0.17). RHGM: the
# horizon T_f (1 − e^{−3t}) of 2 ms stages (N = T/Δt + 1), a stated deviation from the seed's one
# stage more per update, with which θ2 ends 0.103 from x_f although every update converges
# (residual 1e-3), so the receding-horizon law itself ends there: the pose at t = 1 s depends on
# the horizon over the motion (T_f from t = 0: 0.149; growing from 0.1 s: 0.115), trading θ2
# (longer late horizons: slower) against x (shorter: x overshoots). With T_f (1 − e^{−αt}),
# 0.39-0.48 s over t = 0.5-1 s, it is 0.087 at α = 3 (α = 2, 2.5, 4: 0.098, 0.089, 0.098).
SWING_LEG_TUNED_SETTINGS = SWING_LEG_SETTINGS | {
    "t_max": 0.5,
    "n_div": 10,
    "growth": {
        "cgmres": ("linear", 1.0, -0.1),
        "sweep": ("exponential", 2.0),
        "rhgm": ("exponential", 3.0),  # see above
    },
    "n_div_by_method": {"sweep": 50},
    "baumgarte_omega": {"cgmres": 5.0, "sweep": 2.0},
}


# ----------------------------------------------------------------------------- figure helpers

COLOURS = {"cgmres": "tab:blue", "sweep": "tab:orange", "rhgm": "tab:green",
           "preview": "tab:red"}  # fmt: skip
"""One colour per method in every legged reproduction figure."""


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _method_name(run: MethodRun) -> str:
    name = METHOD_NAMES.get(run.method, run.method)
    if run.diverged_at is not None:
        name += f" (diverged at t = {run.diverged_at:.3f} s)"
    return name


def _legend(ax, runs: Sequence[MethodRun], styles: Mapping[str, str] = {},
            extra: Sequence = (), **kwargs) -> None:  # fmt: skip
    """A legend of one entry per method (its colour) and one per line style (the quantity
    it draws), so that every entry means one thing; ``extra`` handles are appended."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=COLOURS.get(r.method, "0.3"), lw=1.5,
                      ls="--" if r.method == "preview" else "-", label=_method_name(r))
               for r in runs]  # fmt: skip
    handles += [Line2D([], [], color="k", ls=ls, lw=1.1, label=name) for name, ls in styles.items()]
    ax.legend(handles=[*handles, *extra], **{"fontsize": 8, **kwargs})


def _plot_steady(ax, runs: Sequence[MethodRun], get: Callable, ls: str = "-",
                 lw: float = 1.1) -> None:  # fmt: skip
    """``get(run)`` against time for each run, the axis scaled to the runs that did not
    diverge and a diverged run cut where it leaves that range."""
    steady = [r for r in runs if r.diverged_at is None] or list(runs)
    values = np.concatenate([np.ravel(get(r)) for r in steady])
    values = values[np.isfinite(values)]
    for r in runs:
        y = np.asarray(get(r), dtype=float)
        if r.diverged_at is not None and values.size:
            y = clip_diverged(y, values.min(), values.max())
        ax.plot(r.t, y, ls, color=COLOURS.get(r.method, "0.3"), lw=lw)
    if values.size and len(steady) < len(runs):
        lo, hi = values.min(), values.max()
        pad = 0.08 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
        ax.set_ylim(lo - pad, hi + pad)


def _residual_panel(ax, runs: Sequence[MethodRun]) -> None:
    for r in runs:
        ok = np.isfinite(r.opt_error) & (r.opt_error > 0)
        ax.semilogy(r.t[ok], r.opt_error[ok], color=COLOURS.get(r.method, "0.3"), lw=0.9)
    ax.set_ylabel("optimality residual [–] (log)")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)


def _leg_figure(path: Path, cases: Mapping[str, list[MethodRun]], title: str) -> None:
    plt = _pyplot()
    input_label = ("u_θ1: hip torque [N·m]" if set(cases) <= {"nonlinear", "tuned"}
                   else "u_θ1: hip torque [N·m] (—) / θ̈1 [rad/s²] (- -)")  # fmt: skip
    panels = [
        ("CoG x [m]", lambda r: r.x[:, 0]),
        ("CoG height z [m]", lambda r: r.x[:, 1]),
        ("ZMP u_zmp [m]", lambda r: r.u[:, 2]),
        ("θ1 [rad] (from the horizontal)", lambda r: r.x[:, 2]),
        ("θ2 [rad] (relative to link 1)", lambda r: r.x[:, 3]),
        ("foot height [m]", lambda r: foot_heights(r.x)[:, 0]),
        ("slack d [√m]", lambda r: r.x[:, 8]),
        (input_label, lambda r: r.u[:, 3]),
    ]
    fig, axes = plt.subplots(3, 3, figsize=(14, 9))
    styles = {"nonlinear": "-", "linear": "--", "tuned": "-"}
    for ax, (label, get) in zip(axes.flat, panels, strict=False):
        for case, runs in cases.items():
            _plot_steady(ax, runs, get, styles.get(case, "-"))
        ax.set_ylabel(label, fontsize=9)
        ax.set_xlabel("t [s]", fontsize=8)
        ax.grid(alpha=0.3)
    resid = axes.flat[len(panels)]
    for case, runs in cases.items():
        for r in runs:
            ok = np.isfinite(r.opt_error) & (r.opt_error > 0)
            resid.semilogy(r.t[ok], r.opt_error[ok], styles.get(case, "-"),
                           color=COLOURS.get(r.method, "0.3"), lw=0.9)  # fmt: skip
    resid.set_ylabel("optimality residual [–] (log)", fontsize=9)
    resid.set_xlabel("t [s]", fontsize=8)
    resid.grid(alpha=0.3)
    first = next(iter(cases.values()))
    case_styles = {f"{case} swing leg": styles.get(case, "-") for case in cases}
    if len(cases) == 1:
        case_styles = {}
    _legend(axes.flat[0], first, case_styles, fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _write_leg(out_dir, recorder, case, cases, summary, title) -> dict:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    series = {}
    for name, runs in cases.items():
        prefix = "" if name in ("nonlinear", "tuned") else f"{name}_"
        renamed = [MethodRun(prefix + r.method, *[getattr(r, k) for k in
                   ("t", "x", "u", "horizon", "opt_error", "solver_time", "diverged_at")])
                   for r in runs]  # fmt: skip
        series |= _timeseries(renamed)
        ocp = compile_ocp(swing_leg_model(nonlinear=name != "linear"))
        _record(recorder, ocp, renamed, case)
    recorder.text(f"{case}/summary", summary["headline"])
    _leg_figure(out_dir / f"{case}.png", cases, title)
    summary["figure"] = f"{case}.png"
    write_reproduction_dir(out_dir, summary, series)
    return summary


def reproduce_swing_leg(out_dir: Path, recorder: Recorder) -> dict:
    """Table 3 as printed: linear and nonlinear swing leg, every method (seed Fig. 14)."""
    s = SWING_LEG_SETTINGS
    cases, info = {}, {}
    for name, nonlinear in (("nonlinear", True), ("linear", False)):
        cases[name], info[name] = _leg_case(nonlinear, False, s)
    faster = {}
    for m in ("cgmres", "sweep", "rhgm"):
        a = info["nonlinear"]["methods"][m]["pose_error_integral"]
        b = info["linear"]["methods"][m]["pose_error_integral"]
        faster[m] = "nonlinear" if a < b else "linear"
    passed = all(v["passed"] for i in info.values() for v in i["methods"].values())
    summary = {
        "case": "swing-leg",
        "passed": bool(passed),
        "status": "ok",
        "settings": dict(s),
        "table_3_x_f": list(TABLE_3["xf"]),
        "solver_settings_not_in_table_3": (
            "C/GMRES: 20 GMRES iterations, horizon T_f from the start (Newton–GMRES, 5-step "
            "horizon continuation), Baumgarte ω = 20 1/s on the slack; sweep: horizon "
            "T_f(1 − e^{−10t}), up to 3 Newton corrections of λ(t) per update; RHGM: "
            "Gauss–Newton metric (see SWING_LEG_SETTINGS)"
        ),
        "faster_convergence_by_pose_error_integral": faster,
        "cases": info,
        "headline": "; ".join(
            f"{c}/{m}: final [x,z,θ1,θ2] = "
            f"{np.round(info[c]['methods'][m]['final_state'][:4], 3).tolist()}"
            for c in info
            for m in info[c]["methods"]
        )
        + f" (Table 3 x_f = {list(TABLE_3['xf'][:4])})",
    }
    title = ("2-link swing leg on the CoG, foot above the floor by a slack variable (chapter §4, "
             "Table 3 as printed, Fig. 14):\nC/GMRES vs backward sweep vs RHGM, nonlinear (—) "
             "and linear (- -) leg")  # fmt: skip
    return _write_leg(out_dir, recorder, "swing-leg", cases, summary, title)


def reproduce_swing_leg_tuned(out_dir: Path, recorder: Recorder) -> dict:
    """Table 3 with R(u_θ2) = 1, ẋ_f = 0, d_f = √h_f, T_f = 0.5 s, 10 divisions (nonlinear)."""
    s = SWING_LEG_TUNED_SETTINGS
    runs, info = _leg_case(True, True, s)
    summary = {
        "case": "swing-leg-tuned",
        "passed": bool(all(v["passed"] for v in info["methods"].values())),
        "status": "ok",
        "settings": dict(s),
        "deviations_from_table_3": (
            "R(u_θ2) = 1, ẋ_f = 0, d_f = √h_f, T_f = 0.5 s, 10 divisions; solver settings "
            "outside Table 3: C/GMRES 20 GMRES iterations, horizon starting at "
            "0.1 s (Newton–GMRES) growing linearly to 0.5 s, Baumgarte ω = 5 1/s; sweep "
            "50 divisions, horizon T_f(1 − e^{−2t}), Baumgarte ω = 2 1/s, up to 3 Newton "
            "corrections of λ(t) per update; RHGM Gauss–Newton metric, horizon T_f(1 − e^{−3t}) "
            "of 2 ms stages instead of the seed's one stage more per update (θ2 ended 0.103 "
            "from x_f with it, 0.087 with this; see SWING_LEG_TUNED_SETTINGS)"
        ),
        **info,
        "headline": "; ".join(
            f"{m}: final pose error {v['final_pose_error']:.3f}" for m, v in info["methods"].items()
        ),
    }
    title = ("2-link swing leg with the slack-variable foot constraint, Table 3 tuned "
             "(R(u_θ2)=1, ẋ_f=0, d_f=√h_f, T=0.5 s, N=10):\n"
             "C/GMRES vs backward sweep vs RHGM")  # fmt: skip
    return _write_leg(out_dir, recorder, "swing-leg-tuned", {"tuned": runs}, summary, title)


# ----------------------------------------------------------------------------- point mass

SOLE = (0.22, 0.12)  # [m] length × width
POINT_MASS_SETTINGS = {
    "t_final": 2.0,
    "dt": 0.005,
    "t_max": 0.5,
    "n_div": 10,
    "zeta": 200.0,  # 1/dt
    "zmp_start": (-0.07, -0.035),  # inside the sole, 4 and 2.5 cm from its edges
    "zmp_end": (0.07, 0.035),
    "ramp": (0.3, 1.5),  # [s] the ZMP target moves between these times
    # The 8th-power support penalty (weight 1) made C/GMRES diverge here (residual 1.8, ZMP
    # 5 mm outside the sole); the planned ZMP stays inside without it, so it is off.
    "support_weight": 0.0,
    "sweep_newton_steps": 3,  # Newton corrections of λ(t) per update (solvers/sweep.py)
}


def _point_mass_params(s: Mapping) -> Callable[[np.ndarray], np.ndarray]:
    ocp_defaults = np.asarray(point_mass_3d().default_params, dtype=float)
    idx = {n: i for i, n in enumerate(SPATIAL_PARAMS)}
    base = ocp_defaults.copy()
    base[idx["support_w"]] = s["support_weight"]
    for n in ("q_x", "q_y"):
        base[idx[n]] = 10.0
    for n in ("r_u_zmp_x", "r_u_zmp_y"):
        base[idx[n]] = 100.0  # ZMP tracking of the plan
    t0, t1 = s["ramp"]
    a, b = np.asarray(s["zmp_start"]), np.asarray(s["zmp_end"])

    def provider(times):
        w = np.clip((np.asarray(times) - t0) / (t1 - t0), 0.0, 1.0)[:, None]
        zmp = a + w * (b - a)  # (N+1, 2) planned ZMP, also the CoG target (rest above it)
        p = np.tile(base, (len(times), 1))
        p[:, idx["uf_u_zmp_x"]] = zmp[:, 0]
        p[:, idx["uf_u_zmp_y"]] = zmp[:, 1]
        p[:, idx["xf_x"]] = zmp[:, 0]
        p[:, idx["xf_y"]] = zmp[:, 1]
        return p

    return provider


def _point_mass_runs(s: Mapping):
    """The three methods on the point-mass motion: (ocp, x0, params provider, runs)."""
    d = point_mass_3d()
    ocp = compile_ocp(d)
    elim = eliminate_inputs(d, ["u_zmp_x", "u_zmp_y"], offsets={"u_z": GRAVITY})
    x0 = np.array([*s["zmp_start"], 1.0, 0.0, 0.0, 0.0])
    params = _point_mass_params(s)
    runs = _run_methods(
        ocp, elim, x0, dt=s["dt"], t_final=s["t_final"], t_max=s["t_max"], n_div=s["n_div"],
        zeta=s["zeta"], params=params, sweep_newton_steps=s["sweep_newton_steps"],
    )  # fmt: skip
    return ocp, x0, params, runs


def reproduce_point_mass(out_dir: Path, recorder: Recorder) -> dict:
    """Seed Fig. 9: the ZMP moves inside one sole from an initial to a terminal point."""
    s = POINT_MASS_SETTINGS
    ocp, _, _, runs = _point_mass_runs(s)
    cols = ((0, 2, 3, 5, 3), (1, 2, 4, 5, 4))
    methods = {}
    half = np.asarray(SOLE) / 2
    for r in runs:
        st = _stats(r, s["dt"], zmp_cols=cols)
        zmp = r.u[:, 3:5]
        margin = np.min(half - np.abs(zmp), axis=1)
        st["zmp_margin_min"] = float(np.nanmin(margin))
        st["criteria"]["zmp_margin_min"] = {
            "value": st["zmp_margin_min"], "threshold": 0.0, "passed": bool(np.nanmin(margin) > 0)
        }  # fmt: skip
        st["zmp_final"] = zmp[-1].tolist()
        st["zmp_final_error"] = float(np.abs(zmp[-1] - np.asarray(s["zmp_end"])).max())
        st["passed"] &= st["zmp_margin_min"] > 0
        methods[r.method] = st
    summary = {
        "case": "point-mass",
        "passed": bool(all(m["passed"] for m in methods.values())),
        "status": "ok",
        "settings": dict(s),
        "sole": list(SOLE),
        "methods": methods,
        "headline": "; ".join(
            f"{m}: ZMP {np.round(v['zmp_final'], 3).tolist()}, margin ≥ {v['zmp_margin_min']:.3f} m"
            for m, v in methods.items()
        ),
    }
    _write(out_dir, recorder, ocp, runs, "point-mass", summary, "",
           figure=lambda path: _point_mass_figure(path, runs, s))  # fmt: skip
    return summary


def _point_mass_figure(path: Path, runs: list[MethodRun], s: Mapping) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), gridspec_kw={"width_ratios": [1.2, 1, 1]})
    ax = axes[0]
    lx, ly = SOLE
    ax.add_patch(plt.Rectangle((-lx / 2, -ly / 2), lx, ly, fill=False, color="k", lw=1.5))
    for r in runs:
        colour = COLOURS.get(r.method, "0.3")
        ax.plot(r.u[:, 3], r.u[:, 4], "-", color=colour, lw=1.2)
        ax.plot(r.x[:, 0], r.x[:, 1], ":", color=colour, lw=1.2)
    start, = ax.plot(*s["zmp_start"], "o", color="k", ms=7, ls="none", label="initial ZMP")
    end, = ax.plot(*s["zmp_end"], "s", color="k", mfc="none", ms=8, ls="none",
                   label="terminal ZMP")  # fmt: skip
    from matplotlib.patches import Patch

    sole = Patch(fill=False, edgecolor="k", lw=1.5, label=f"sole {lx:g} × {ly:g} m")
    ax.set_aspect("equal")
    ax.set_xlim(-lx / 2 - 0.02, lx / 2 + 0.02)
    ax.set_ylim(-ly / 2 - 0.02, ly / 2 + 0.02)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("plan view: ZMP and CoG on the ground", fontsize=10)
    ax.grid(alpha=0.3)
    _legend(ax, runs, {"ZMP": "-", "CoG": ":"}, extra=(sole, start, end), fontsize=7,
            loc="upper center", bbox_to_anchor=(0.5, -0.18), ncols=3)  # fmt: skip
    _plot_steady(axes[1], runs, lambda r: r.u[:, 3], "-")
    _plot_steady(axes[1], runs, lambda r: r.x[:, 0], ":")
    axes[1].set_ylabel("x [m]")
    axes[1].set_xlabel("t [s]")
    axes[1].set_title("ZMP x (—) and CoG x (···) against time", fontsize=10)
    axes[1].grid(alpha=0.3)
    _residual_panel(axes[2], runs)
    axes[2].set_title("optimality residual of each update", fontsize=10)
    fig.suptitle("3D point mass, the ZMP crossing one sole (chapter §3.3-3.4.1, Fig. 9): "
                 + " vs ".join(METHOD_NAMES.get(r.method, r.method) for r in runs))  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")  # legends outside the axes kept
    plt.close(fig)


# ----------------------------------------------------------------------------- pseudo-ZMP

PSEUDO_ZMP_SETTINGS = {
    "mass": 45.0,  # [kg] the bundled biped's mass, to express the ankle torque in N·m
    "preview_time": 1.6,  # [s] Kajita's preview of the ZMP reference
}


def _ankle_torque(u: np.ndarray, mass: float) -> np.ndarray:
    """Ankle torque [N·m] (roll, pitch) of a point mass with the ankle at the sole centre.

    The ground reaction m u_z (u_z = z̈ + g) acts at the ZMP p on the ground, so its moment
    about the ankle (the origin, height 0) is p × F: τ_roll = m u_z p_y, τ_pitch = −m u_z p_x.
    Columns of u: [u_x, u_y, u_z, u_zmp_x, u_zmp_y].
    """
    return mass * u[:, 2:3] * np.column_stack([u[:, 4], -u[:, 3]])


def reproduce_pseudo_zmp(out_dir: Path, recorder: Recorder) -> dict:
    """The conventional method (chapter eq. 3.3-3.4) beside the RHC point mass, on one motion.

    The conventional method fixes the CoG height (z = h_ref, eq. 3.3 with k = 0), so the ZMP
    is p = c − (h/g) c̈ and the whole balancing moment is the ankle torque (eq. 3.4); its CoG
    path follows from the ZMP path by the preview servo of Kajita et al. (2003)
    (:mod:`zmpwalk.preview`). The RHC point mass moves the same ZMP from the same initial to
    the same terminal point (the ``point-mass`` case) with its height free. Both report the
    ankle torque their solution implies, the CoG paths and the CoG height range.
    """
    from zmpwalk.preview import PreviewController, preview_gains

    s = POINT_MASS_SETTINGS
    ps = PSEUDO_ZMP_SETTINGS
    ocp, x0, params, runs = _point_mass_runs(s)
    # The conventional method on the same ZMP reference (the plan's u_f(u_zmp)), at h = 1 m.
    height = float(x0[2])
    gains = preview_gains(s["dt"], height, preview_time=ps["preview_time"])
    t = runs[0].t
    n_prev = gains.n_preview
    ahead = t[0] + np.arange(len(t) + n_prev + 1) * s["dt"]
    idx = {n: i for i, n in enumerate(SPATIAL_PARAMS)}
    p_ref = params(ahead)
    ref = p_ref[:, [idx["uf_u_zmp_x"], idx["uf_u_zmp_y"]]]  # (K + N_L + 1, 2)
    ctrl = PreviewController(gains, com_xy=x0[:2])
    xs = np.empty((len(t), 6))
    us = np.empty((len(t), 5))
    times = np.empty(len(t))
    for k in range(len(t)):
        st = ctrl.state.copy()
        xs[k] = [st[0, 0], st[1, 0], height, st[0, 1], st[1, 1], 0.0]
        us[k] = [st[0, 2], st[1, 2], GRAVITY, *ctrl.zmp()]
        start = time.perf_counter()
        ctrl.step(ref[k : k + n_prev + 1])
        times[k] = time.perf_counter() - start
    preview = MethodRun(
        "preview", t, xs, us, np.full(len(t), ps["preview_time"]), np.full(len(t), np.nan), times
    )
    runs.append(preview)
    half = np.asarray(SOLE) / 2
    methods = {}
    for r in runs:
        tau = _ankle_torque(r.u, ps["mass"])
        margin = np.min(half - np.abs(r.u[:, 3:5]), axis=1)
        methods[r.method] = {
            "diverged_at": r.diverged_at,
            "ankle_torque_peak": np.nanmax(np.abs(tau), axis=0).tolist(),  # [roll, pitch] N·m
            "ankle_torque_rms": np.sqrt(np.nanmean(tau**2, axis=0)).tolist(),
            "cog_height_range": float(np.nanmax(r.x[:, 2]) - np.nanmin(r.x[:, 2])),
            "zmp_margin_min": float(np.nanmin(margin)),
            "cog_final": r.x[-1, :3].tolist(),
            "solver_time_median": float(np.median(r.solver_time[np.isfinite(r.solver_time)])),
        }
    for r in runs[:-1]:
        methods[r.method]["cog_path_max_difference_to_preview"] = float(
            np.nanmax(np.linalg.norm(r.x[:, :2] - xs[:, :2], axis=1))
        )
    ok = all(m["diverged_at"] is None and m["zmp_margin_min"] > 0 for m in methods.values())
    summary = {
        "case": "pseudo-zmp",
        "passed": bool(ok),
        "status": "ok",
        "settings": {**dict(s), **ps},
        "sole": list(SOLE),
        "ankle": "at the sole centre (the origin), height 0",
        "methods": methods,
        "headline": "; ".join(
            f"{m}: peak ankle torque (roll, pitch) = {np.round(v['ankle_torque_peak'], 1).tolist()}"
            f" N·m, CoG height range {v['cog_height_range'] * 1000:.1f} mm"
            for m, v in methods.items()
        ),
    }
    _write(out_dir, recorder, ocp, runs, "pseudo-zmp", summary, "",
           figure=lambda path: _pseudo_zmp_figure(path, runs, ps["mass"]))  # fmt: skip
    return summary


def _pseudo_zmp_figure(path: Path, runs: list[MethodRun], mass: float) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(18, 4.4), gridspec_kw={"width_ratios": [1.3, 1, 1, 1]})
    for r in runs:
        colour = COLOURS.get(r.method, "0.3")
        style = "--" if r.method == "preview" else "-"
        tau = _ankle_torque(r.u, mass)
        axes[0].plot(r.x[:, 0], r.x[:, 1], style, color=colour, lw=1.2)
        axes[1].plot(r.t, r.x[:, 2], style, color=colour, lw=1.2)
        axes[2].plot(r.t, tau[:, 1], style, color=colour, lw=1.2)
        axes[3].plot(r.t, tau[:, 0], style, color=colour, lw=1.2)
    axes[0].set_xlabel("x [m]")
    axes[0].set_ylabel("y [m]")
    axes[0].set_title("plan view: CoG ground path", fontsize=10)
    axes[0].set_aspect("equal", adjustable="datalim")
    for ax, label in zip(axes[1:], ("CoG height z [m]", "ankle pitch torque [N·m]",
                                    "ankle roll torque [N·m]"), strict=True):  # fmt: skip
        ax.set_ylabel(label)
        ax.set_xlabel("t [s]")
        ax.set_title(label.split(" [")[0], fontsize=10)
    for ax in axes:
        ax.grid(alpha=0.3)
    _legend(axes[0], runs, fontsize=7)
    fig.suptitle("Constant-height ZMP method (chapter eq. 3.3-3.4, ankle torque from the LIPM "
                 f"preview) vs the RHC with the ZMP as an input ({mass:g} kg)")  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")  # legends outside the axes kept
    plt.close(fig)


# ----------------------------------------------------------------------------- walking ZMP plans

# Shared by biped-zmp and trot-zmp (measurements in docs/legged_models.md):
# - Δt = 10 ms for every method (plant, C/GMRES and sweep updates, RHGM's stage length): RHGM's
#   grid is Δτ = Δt, so a 1 s horizon is 100 stages at 10 ms (≈ 5 ms per update) but 500 at
#   2 ms (40 ms per update, too slow for the test budget); C/GMRES at 2 ms gave the same margin.
# - Horizon T = 1.0 s (about one step, docs/method.md §7) fixed from the start, 20 divisions; a
#   linearly growing horizon let the C/GMRES ZMP leave the sole by 1.8 cm at the first transfer.
#   RHGM too starts at the full horizon (100 stages, converged by the first update): with the
#   seed's growth of one stage per update its horizon was only 0.5-0.6 s at the first transfer
#   (t = 0.5-0.6 s), too short to prepare the CoG, so the ZMP moved onto the stance sole with
#   the CoG still between the feet and the CoG (an inverted pendulum, ω = 3.5 1/s) fell away
#   from it, each update converged (residual ≤ 1e-3 until t = 1.9 s): height −6.5 m, 8.7 m off
#   the plan, residual 296 at t = 2-2.7 s. From the full horizon: height ≤ 8.7 cm off, ≤ 17 cm
#   from the plan, residual ≤ 1e-3 (trot: distance 1.41 → 0.39 cm).
# - RHGM solves the point mass with u_x, u_y eliminated (u_x = (x − u_zmp) u_z / z), so the ZMP
#   stays an input: with u_zmp eliminated instead, the tracking term r (x − z u_x/u_z − target)²
#   couples x and u, which the Gauss–Newton metric (no L_xu) does not see, and RHGM's ZMP lagged
#   the first transfer (7 cm short of the stance sole, margin −1.0 cm; r ≥ 3000 diverged).
WALK_SETTINGS = {
    "dt": 0.01,
    "t_max": 1.0,
    "n_div": 20,
    "zeta": 100.0,  # 1/dt
    "horizon_growth": "fixed",  # every method, RHGM included (see above)
    "gmres_iterations": 30,  # 10 left C = 0 off by 1.7 cm of ZMP (biped): the Krylov error
    "rhgm_iterations": 40,
    "rhgm_metric": "gauss-newton",
    "rhgm_eliminate": ("u_x", "u_y"),
    # Up to 3 Newton corrections of λ(t) per update while ‖F‖ > 1e-3 (solvers/sweep.py): the
    # sweep's transversality error was 4.9 / 26 (biped, median / max) and 5.3 / 7.1 (trot)
    # without them, ≤ 1e-3 with them.
    "sweep_newton_steps": 3,
    "r_zmp": 3000.0,  # R(u_zmp): tracking of the planned ZMP
    "q_xy": 1.0,  # Q(x, y): the CoG target is the ZMP target
    "q_dxy": 0.1,
    "sf_xy": 1.0,
    "sf_dxy": 1.0,
}

BIPED_ZMP_SETTINGS = WALK_SETTINGS | {
    "n_steps": 6,
    "step_length": 0.3,
    "step_width": 0.2,
    "single_support": 0.6,
    "double_support": 0.1,  # 0.7 s per step
    "start_delay": 0.5,
    "cog_height": 0.8,
    # The support-box penalty w((u_zmp − c)/a)⁸ with c the ZMP target and a the sole's half
    # size less 1.5 cm: the sole translated along the target path stays inside the planned
    # support (in double support the hull of both soles contains every translate between
    # them). RHGM only: with the seed's growing horizon it kept RHGM's ZMP on the sole at the
    # transfers (margin 0.2 → 2.2 cm); from the full horizon RHGM is inside without it too
    # (margin 4.28 cm without, 4.29 with). C/GMRES with it diverged (residual 1e9 at the end, as
    # in point-mass), the sweep is inside without it.
    "support_weight": {"rhgm": 10.0},
    "support_shrink": 0.015,
}

TROT_ZMP_SETTINGS = WALK_SETTINGS | {
    "n_steps": 8,
    "step_length": 0.1,  # body advance per step; each swing moves its pair 0.2 m
    "step_duration": 0.3,
    "start_delay": 0.5,
    "cog_height": 0.35,  # the trunk of assets/quadruped.xml stands at 0.373 m
    # The sweep's forward Euler–Lagrange march over T = 1 s amplifies by about e^{ω T}
    # (ω = √(g/z) = 5.3 1/s): it diverged at 0.02 s; T = 0.5 s over 50 divisions holds.
    "t_max_by_method": {"sweep": 0.5},
    "n_div_by_method": {"sweep": 50},
}

BIPED_MARGIN_TOL = 0.01  # [m] acceptance: planned ZMP ≥ 1 cm inside the planned support
TROT_SEGMENT_TOL = 0.015  # [m] acceptance: within 1.5 cm of the diagonal support segment
WALK_ZMP_COLS = ((0, 2, 3, 5, 3), (1, 2, 4, 5, 4))  # point_mass_3d: x, z, ẋ, ż, u_zmp per axis


def biped_zmp_gait(s: Mapping = BIPED_ZMP_SETTINGS):
    """The footstep plan of ``biped-zmp``."""
    from zmpwalk.gait import plan_biped_walk

    return plan_biped_walk(
        n_steps=s["n_steps"], step_length=s["step_length"], step_width=s["step_width"],
        single_support=s["single_support"], double_support=s["double_support"],
        start_delay=s["start_delay"],
    )  # fmt: skip


def trot_zmp_gait(s: Mapping = TROT_ZMP_SETTINGS):
    """The point-foot trot plan of ``trot-zmp``."""
    from zmpwalk.gait import plan_trot

    return plan_trot(
        n_steps=s["n_steps"], step_length=s["step_length"], step_duration=s["step_duration"],
        start_delay=s["start_delay"],
    )  # fmt: skip


def _walk_params(s: Mapping, zmp_target, support_weight: float, support_half) -> Callable:
    """Stage parameters of the 3D point mass following a planned ZMP (and CoG above it)."""
    idx = {n: i for i, n in enumerate(SPATIAL_PARAMS)}
    base = np.asarray(point_mass_3d(height=s["cog_height"]).default_params, dtype=float)
    for names, key in ((("q_x", "q_y"), "q_xy"), (("q_dx", "q_dy"), "q_dxy"),
                       (("sf_x", "sf_y"), "sf_xy"), (("sf_dx", "sf_dy"), "sf_dxy"),
                       (("r_u_zmp_x", "r_u_zmp_y"), "r_zmp")):  # fmt: skip
        base[[idx[n] for n in names]] = s[key]
    base[idx["support_w"]] = support_weight
    base[idx["support_ax"]], base[idx["support_ay"]] = support_half

    def provider(times):
        zmp = zmp_target(np.asarray(times))  # (N+1, 2)
        p = np.tile(base, (len(times), 1))
        for axis, col in enumerate("xy"):
            for name in (f"uf_u_zmp_{col}", f"xf_{col}", f"support_c{col}"):
                p[:, idx[name]] = zmp[:, axis]
        return p

    return provider


def _walk_runs(s: Mapping, zmp_target, support_half=(0.11, 0.06)):
    """Every method on one ZMP plan, each with its own support weight: (ocp, runs)."""
    d = point_mass_3d(height=s["cog_height"])
    ocp = compile_ocp(d)
    elim = eliminate_inputs(d, list(s["rhgm_eliminate"]), offsets={"u_z": GRAVITY})
    x0 = np.array([*zmp_target(0.0), s["cog_height"], 0.0, 0.0, 0.0])
    runs = []
    for method in ("cgmres", "sweep"):
        w = s.get("support_weight", {}).get(method, 0.0)
        runs += _run_methods(
            ocp, elim, x0, dt=s["dt"], t_final=s["t_final"],
            t_max=s.get("t_max_by_method", {}).get(method, s["t_max"]),
            n_div=s.get("n_div_by_method", {}).get(method, s["n_div"]),
            zeta=s["zeta"], params=_walk_params(s, zmp_target, w, support_half),
            schedule=(s["horizon_growth"], 1.0), gmres_iterations=s["gmres_iterations"],
            sweep_newton_steps=s.get("sweep_newton_steps", 0), methods=(method,),
        )  # fmt: skip
    params = _walk_params(s, zmp_target, s.get("support_weight", {}).get("rhgm", 0.0),
                          support_half)  # fmt: skip
    reduced = compile_ocp(elim.reduced)
    rhgm = RHGM(reduced, t_max=s["t_max"], dt=s["dt"], max_iterations=s["rhgm_iterations"],
                params=params, metric=s["rhgm_metric"],
                horizon=HorizonSchedule(s["t_max"], s["horizon_growth"]))  # fmt: skip
    runs.append(closed_loop(ocp, _Expanded(rhgm, elim, params), x0, dt=s["dt"],
                            t_final=s["t_final"]))  # fmt: skip
    return ocp, runs


class _Expanded:
    """A solver of the reduced problem seen as one of the full problem: each update returns the
    full input (seed order) of the reduced solution's first input at the current state, so the
    plant is the full point mass with every input held, as for C/GMRES and the sweep (with u_x
    eliminated, the reduced plant would hold u_zmp instead, and ẍ would vary over the hold)."""

    def __init__(self, solver, elim: Elimination, params: Callable):
        self.solver, self.elim, self.params = solver, elim, params
        self.name = solver.name

    def update(self, t: float, x) -> np.ndarray:
        u = self.solver.update(t, x)
        return self.elim.full_input(x, u, self.params(np.array([t]))[0])

    def __getattr__(self, name):  # status, opt_error, horizon_length
        return getattr(self.solver, name)


def _criterion(st: dict, key: str, value: float, threshold: float, op: str) -> None:
    passed = bool(value <= threshold if op == "<=" else value >= threshold)
    st[key] = float(value)
    st["criteria"][key] = {"value": float(value), "threshold": threshold, "passed": passed}
    st["passed"] = bool(st["passed"] and passed)


COG_HEIGHT_TOL = 0.1  # [m] the CoG keeps its planned height within 10 cm (a sanity bound)
COG_OFFSET_TOL = 0.3  # [m] and stays within 30 cm of the ZMP target horizontally


def _cog_checks(st: dict, run: MethodRun, s: Mapping, gait) -> None:
    """The walk itself is sane: a ZMP on the plan with the CoG far away or fallen is not."""
    ok = np.isfinite(run.x).all(axis=1)
    x, t = run.x[ok], run.t[ok]
    height = np.abs(x[:, 2] - s["cog_height"]).max()
    offset = np.linalg.norm(x[:, :2] - gait.zmp_target(t), axis=1).max()
    _criterion(st, "cog_height_error_max", height, COG_HEIGHT_TOL, "<=")
    _criterion(st, "cog_zmp_target_distance_max", offset, COG_OFFSET_TOL, "<=")


def zmp_sway(gait, run: MethodRun) -> list[dict]:
    """The seed's sole-design index (§3.4.1): the planned ZMP's sway in each single support.

    Per step: the extent in x and y (the stance sole's frame) of the planned ZMP relative to
    the stance sole centre over the ticks of the single-support phase, and the smallest sole
    centred on that point that contains it, 2 max|Δx| × 2 max|Δy| [m].
    """
    from zmpwalk.gait import SupportPhase

    out = []
    for i, ph in enumerate(p for p in gait.phases if p.kind is not SupportPhase.DOUBLE):
        rows = (run.t >= ph.start) & (run.t < ph.end) & np.isfinite(run.u).all(axis=1)
        stance = ph.left if ph.kind is SupportPhase.LEFT else ph.right
        c, s = math.cos(stance.yaw), math.sin(stance.yaw)
        rel = (run.u[rows, 3:5] - np.array(stance.position)) @ np.array([[c, -s], [s, c]])
        lo, hi = rel.min(axis=0), rel.max(axis=0)
        out.append({
            "step": i + 1,
            "stance": stance.side.value,
            "x_range": [float(lo[0]), float(hi[0])],
            "y_range": [float(lo[1]), float(hi[1])],
            "smallest_sole": (2 * np.abs(rel).max(axis=0)).tolist(),
        })  # fmt: skip
    return out


def reproduce_biped_zmp(out_dir: Path, recorder: Recorder) -> dict:
    """Seed §3.4.1: the 3D point mass walks 6 steps; the ZMP moves sole to sole, inside.

    Acceptance per method: the planned ZMP u_zmp ≥ 1 cm inside the planned support
    (``BipedGait.support_polygon``: the stance sole, the hull of both in double support) at
    every tick, and the ZMP from the logged velocities within 1 mm of u_zmp. Reported: the ZMP
    sway per step (:func:`zmp_sway`).
    """
    from zmpwalk.geometry import signed_margin

    s = BIPED_ZMP_SETTINGS
    gait = biped_zmp_gait(s)
    s = s | {"t_final": gait.duration}
    half = (SOLE[0] / 2 - s["support_shrink"], SOLE[1] / 2 - s["support_shrink"])
    start = time.perf_counter()
    ocp, runs = _walk_runs(s, gait.zmp_target, half)
    elapsed = time.perf_counter() - start
    methods = {}
    for r in runs:
        st = _stats(r, s["dt"], zmp_cols=WALK_ZMP_COLS)
        ok = np.isfinite(r.u).all(axis=1)
        margin = np.array([signed_margin(z, gait.support_polygon(t, *SOLE))
                           for t, z in zip(r.t[ok], r.u[ok, 3:5], strict=True)])  # fmt: skip
        _criterion(st, "zmp_margin_min", margin.min(), BIPED_MARGIN_TOL, ">=")
        st["zmp_margin_min_at"] = float(r.t[ok][margin.argmin()])
        st["zmp_tracking_max"] = float(
            np.linalg.norm(r.u[ok, 3:5] - gait.zmp_target(r.t[ok]), axis=1).max()
        )
        _cog_checks(st, r, s, gait)
        st["sway"] = zmp_sway(gait, r)
        st["smallest_sole"] = np.max([w["smallest_sole"] for w in st["sway"]], axis=0).tolist()
        methods[r.method] = st
    summary = {
        "case": "biped-zmp",
        "passed": bool(all(m["passed"] for m in methods.values())),
        "status": "ok",
        "settings": dict(s),
        "sole": list(SOLE),
        "run_time": elapsed,
        "methods": methods,
        "headline": "; ".join(
            f"{m}: margin ≥ {v['zmp_margin_min'] * 100:.1f} cm, ZMP sway needs a sole of "
            f"{v['smallest_sole'][0]:.3f} × {v['smallest_sole'][1]:.3f} m"
            for m, v in methods.items()
        ),
    }
    _write(out_dir, recorder, ocp, runs, "biped-zmp", summary, "",
           figure=lambda path: _biped_zmp_figure(path, runs, gait, methods))  # fmt: skip
    return summary


def _biped_zmp_figure(path: Path, runs: list[MethodRun], gait, methods: Mapping) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from zmpwalk.gait import SupportPhase

    plt = _pyplot()
    fig = plt.figure(figsize=(15, 9))
    grid = fig.add_gridspec(2, 3, height_ratios=(1.1, 1))
    plan = fig.add_subplot(grid[0, :])
    lx, ly = SOLE
    soles = {(f.side, f.position) for p in gait.phases for f in (p.left, p.right)}
    side_colour = {"left": "tab:purple", "right": "tab:brown"}
    for side, (x, y) in soles:
        plan.add_patch(plt.Rectangle((x - lx / 2, y - ly / 2), lx, ly, fill=False,
                                     color=side_colour[side.value], lw=1.0))  # fmt: skip
    t_plan = np.linspace(0, gait.duration, 800)
    plan.plot(*gait.zmp_target(t_plan).T, "k--", lw=0.8)
    for r in runs:
        colour = COLOURS.get(r.method, "0.3")
        plan.plot(r.u[:, 3], r.u[:, 4], "-", color=colour, lw=1.1)
        plan.plot(r.x[:, 0], r.x[:, 1], ":", color=colour, lw=1.1)
    xs = [x for _, (x, _) in soles]
    plan.set_xlim(min(xs) - 0.2, max(xs) + 0.2)  # a run-away CoG would hide the soles
    plan.set_ylim(-0.25, 0.25)
    plan.set_aspect("equal")
    plan.set_xlabel("x [m]")
    plan.set_ylabel("y [m]")
    plan.set_title(f"plan view: soles {lx:g} × {ly:g} m, the ZMP and the CoG", fontsize=10)
    plan.grid(alpha=0.3)
    extra = (Line2D([], [], color="k", ls="--", lw=0.8, label="planned ZMP target"),
             Patch(fill=False, edgecolor=side_colour["left"], label="left sole"),
             Patch(fill=False, edgecolor=side_colour["right"], label="right sole"))  # fmt: skip
    _legend(plan, runs, {"ZMP": "-", "CoG": ":"}, extra=extra, loc="upper left",
            bbox_to_anchor=(1.01, 1.0))  # fmt: skip
    zy, margin, resid = (fig.add_subplot(grid[1, i]) for i in range(3))
    for p in gait.phases:
        if p.kind is not SupportPhase.DOUBLE:
            zy.axvspan(p.start, p.end, color="0.92", lw=0)
    _plot_steady(zy, runs, lambda r: r.u[:, 4])
    zy.plot(t_plan, gait.zmp_target(t_plan)[:, 1], "k--", lw=0.8)
    zy.set_ylabel("ZMP y [m]")
    zy.set_xlabel("t [s] (grey: single support)")
    zy.set_title("lateral ZMP against its target (- -)", fontsize=10)
    zy.grid(alpha=0.3)
    _plot_steady(margin, runs, lambda r: 1e3 * np.array(
        [_margin_at(gait, t, z) for t, z in zip(r.t, r.u[:, 3:5], strict=True)]))  # fmt: skip
    margin.axhline(1e3 * BIPED_MARGIN_TOL, color="k", ls="--", lw=0.8)
    margin.set_ylabel("ZMP margin [mm]")
    margin.set_xlabel("t [s]")
    margin.set_title(f"margin in the planned support (- -: {1e3 * BIPED_MARGIN_TOL:g} mm)",
                     fontsize=10)  # fmt: skip
    margin.grid(alpha=0.3)
    _residual_panel(resid, runs)
    resid.set_title("optimality residual of each update", fontsize=10)
    sway = "; ".join(f"{METHOD_NAMES.get(m, m)} {v['smallest_sole'][0]:.3f} × "
                     f"{v['smallest_sole'][1]:.3f} m" for m, v in methods.items())  # fmt: skip
    fig.suptitle("Biped ZMP over 6 steps, sole to sole (chapter §3.4.1): "
                 + " vs ".join(METHOD_NAMES.get(r.method, r.method) for r in runs)
                 + f"\nsmallest sole holding the ZMP sway: {sway}", fontsize=11)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")  # legends outside the axes kept
    plt.close(fig)


def _margin_at(gait, t: float, zmp) -> float:
    from zmpwalk.geometry import signed_margin

    if not np.isfinite(zmp).all():
        return math.nan
    return signed_margin(zmp, gait.support_polygon(t, *SOLE))


def trot_support_distance(gait, t: float, zmp) -> float:
    """Distance [m] of a ZMP to the trot's support at t: to the diagonal segment in diagonal
    support, outside distance (0 inside) to the four feet's polygon in four-foot support."""
    from zmpwalk.geometry import convex_hull, point_segment_distance, signed_margin

    feet = gait.support_points(t)
    if len(feet) == 2:
        return point_segment_distance(zmp, feet[0], feet[1])
    return max(0.0, -signed_margin(zmp, convex_hull(feet)))


def reproduce_trot_zmp(out_dir: Path, recorder: Recorder) -> dict:
    """Seed §3.4.2, Fig. 11: a point-foot trot, the ZMP along the crossing diagonal segments.

    Acceptance per method: the planned ZMP within 1.5 cm of the diagonal support segment at
    every tick (of the support polygon in the four-foot stances at the start and the end), and
    the ZMP from the logged velocities within 1 mm of u_zmp.
    """
    s = TROT_ZMP_SETTINGS
    gait = trot_zmp_gait(s)
    s = s | {"t_final": gait.duration}
    start = time.perf_counter()
    ocp, runs = _walk_runs(s, gait.zmp_target)
    elapsed = time.perf_counter() - start
    methods = {}
    for r in runs:
        st = _stats(r, s["dt"], zmp_cols=WALK_ZMP_COLS)
        ok = np.isfinite(r.u).all(axis=1)
        dist = np.array([trot_support_distance(gait, t, z)
                         for t, z in zip(r.t[ok], r.u[ok, 3:5], strict=True)])  # fmt: skip
        _criterion(st, "support_distance_max", dist.max(), TROT_SEGMENT_TOL, "<=")
        st["support_distance_max_at"] = float(r.t[ok][dist.argmax()])
        _cog_checks(st, r, s, gait)
        st["zmp_tracking_max"] = float(
            np.linalg.norm(r.u[ok, 3:5] - gait.zmp_target(r.t[ok]), axis=1).max()
        )
        methods[r.method] = st
    summary = {
        "case": "trot-zmp",
        "passed": bool(all(m["passed"] for m in methods.values())),
        "status": "ok",
        "settings": dict(s),
        "feet": "point feet at (±0.25, ±0.15) m about the trunk (assets/quadruped.xml hips)",
        "run_time": elapsed,
        "methods": methods,
        "headline": "; ".join(
            f"{m}: ZMP ≤ {v['support_distance_max'] * 100:.2f} cm from the support segment"
            for m, v in methods.items()
        ),
    }
    _write(out_dir, recorder, ocp, runs, "trot-zmp", summary, "",
           figure=lambda path: _trot_zmp_figure(path, runs, gait))  # fmt: skip
    return summary


def _trot_zmp_figure(path: Path, runs: list[MethodRun], gait) -> None:
    from matplotlib.lines import Line2D

    plt = _pyplot()
    fig = plt.figure(figsize=(15, 9))
    grid = fig.add_gridspec(2, 3, height_ratios=(1.1, 1))
    plan = fig.add_subplot(grid[0, :])
    pair_colour = ("tab:purple", "tab:brown")
    pair_names: dict[int, str] = {}
    for i, p in enumerate(gait.phases):
        if len(p.stance) != 2:
            continue
        a, b = (p.foot(n) for n in p.stance)
        plan.plot([a[0], b[0]], [a[1], b[1]], "-o", color=pair_colour[i % 2], lw=0.9, ms=3,
                  alpha=0.7)  # fmt: skip
        pair_names.setdefault(i % 2, "–".join(str(n) for n in p.stance))
    t_plan = np.linspace(0, gait.duration, 800)
    plan.plot(*gait.zmp_target(t_plan).T, "k--", lw=0.8)
    for r in runs:
        colour = COLOURS.get(r.method, "0.3")
        plan.plot(r.u[:, 3], r.u[:, 4], "-", color=colour, lw=1.1)
        plan.plot(r.x[:, 0], r.x[:, 1], ":", color=colour, lw=1.1)
    plan.set_aspect("equal")
    plan.set_xlabel("x [m]")
    plan.set_ylabel("y [m]")
    plan.set_title("plan view: the diagonal support segments (point feet), the ZMP and the CoG",
                   fontsize=10)  # fmt: skip
    plan.grid(alpha=0.3)
    extra = [Line2D([], [], color="k", ls="--", lw=0.8, label="planned ZMP target")]
    for k, name in sorted(pair_names.items()):
        extra.append(Line2D([], [], color=pair_colour[k], marker="o", ms=3,
                            label=f"support segment {name}"))  # fmt: skip
    _legend(plan, runs, {"ZMP": "-", "CoG": ":"}, extra=extra, loc="upper left",
            bbox_to_anchor=(1.01, 1.0))  # fmt: skip
    zy, dist, resid = (fig.add_subplot(grid[1, i]) for i in range(3))
    _plot_steady(zy, runs, lambda r: r.u[:, 4])
    zy.plot(t_plan, gait.zmp_target(t_plan)[:, 1], "k--", lw=0.8)
    zy.set_ylabel("ZMP y [m]")
    zy.set_xlabel("t [s]")
    zy.set_title("lateral ZMP against its target (- -)", fontsize=10)
    zy.grid(alpha=0.3)

    def distance(r: MethodRun) -> np.ndarray:
        pairs = zip(r.t, r.u[:, 3:5], strict=True)
        return 1e3 * np.array([trot_support_distance(gait, t, z) if np.isfinite(z).all()
                               else math.nan for t, z in pairs])  # fmt: skip

    _plot_steady(dist, runs, distance)
    dist.axhline(1e3 * TROT_SEGMENT_TOL, color="k", ls="--", lw=0.8)
    dist.set_ylabel("distance [mm]")
    dist.set_xlabel("t [s]")
    dist.set_title(f"ZMP to the support segment (- -: {1e3 * TROT_SEGMENT_TOL:g} mm)",
                   fontsize=10)  # fmt: skip
    dist.grid(alpha=0.3)
    _residual_panel(resid, runs)
    resid.set_title("optimality residual of each update", fontsize=10)
    fig.suptitle("Quadruped trot, the ZMP along the crossing diagonals (chapter §3.4.2, Fig. 11): "
                 + " vs ".join(METHOD_NAMES.get(r.method, r.method) for r in runs),
                 fontsize=11)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")  # legends outside the axes kept
    plt.close(fig)
