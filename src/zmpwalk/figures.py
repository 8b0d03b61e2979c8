"""The summary figure of a closed-loop run directory (``summary.png``).

One page a researcher can put on a slide, drawn from the run's own files only
(``summary.json``, ``timeseries.npz``, ``model.mjb``):

- plan view: the measured support polygon once per contact phase, the reference and measured
  ZMP, the CoM and its reference on the ground;
- ZMP x and y against time with the measured support polygon's extent along that axis;
- the lateral CoM against the RHC's plan (its reference; the planned CoM from every 0.1 s);
- commanded joint torques as a fraction of their actuator limits;
- the RHC's solve time and optimality residual (log scales);
- pushes (from ``xfrc_applied``) shaded and a fall or stop marked in every time panel; the
  title names the scenario and the verdict.

:func:`load_run` reads a run directory into a :class:`RunData`; :func:`summary_figure` draws
it (matplotlib only, no MuJoCo); :func:`write_summary_figure` does both and saves the PNG.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from zmpwalk.errors import UsageError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "FIGURE_FILE",
    "RunData",
    "load_run",
    "push_intervals",
    "summary_figure",
    "write_summary_figure",
]

FIGURE_FILE = "summary.png"

_REQUIRED = ("t", "ctrl", "xfrc_applied", "zmp_ref", "zmp_measured", "support_polygon",
             "cog_ref", "cog", "solver_time", "opt_error")  # fmt: skip
"""``timeseries.npz`` keys the figure reads (README)."""

# one colour per signal, the same in every panel
_REF = "tab:blue"
_MEASURED = "tab:red"
_COM = "tab:green"
_PUSH = "tab:orange"
_STOP = "black"
_AXES = ("tab:blue", "tab:orange", "tab:green")  # x, y, z


@dataclass(frozen=True)
class RunData:
    """What the summary figure needs from one run directory.

    Attributes:
        name: Scenario name.
        summary: ``summary.json`` as read.
        ts: ``timeseries.npz`` arrays by key (README).
        ctrl_limit: Per actuator, the largest ``|ctrl|`` its model allows (nu,), inf if
            unlimited; None without ``model.mjb``.
        actuator_names: (nu,) names, ``ctrl0``... without ``model.mjb``.
        body_names: (nbody,) names, for the pushed bodies.
        plan_horizon: The RHC's horizon T [s] from ``scenario.toml`` (its node times for
            ``horizon_com``), None if unknown.
    """

    name: str
    summary: Mapping[str, Any]
    ts: Mapping[str, np.ndarray]
    ctrl_limit: np.ndarray | None = None
    actuator_names: Sequence[str] = ()
    body_names: Sequence[str] = field(default_factory=tuple)
    plan_horizon: float | None = None


def _model_limits(path: Path) -> tuple[np.ndarray, list[str], list[str]]:
    """Per-actuator bound on |ctrl| from ctrlrange and forcerange/gear, and names."""
    import mujoco

    try:
        model = mujoco.MjModel.from_binary_path(str(path))
    except Exception as exc:  # MuJoCo raises ValueError or its own errors on a bad file
        raise UsageError(f"{path}: not a MuJoCo binary model ({exc})") from None
    nu = model.nu
    limit = np.full(nu, np.inf)
    for a in range(nu):
        if model.actuator_ctrllimited[a]:
            limit[a] = np.abs(model.actuator_ctrlrange[a]).max()
        gear = abs(model.actuator_gear[a, 0])
        if model.actuator_forcelimited[a] and gear > 0:
            limit[a] = min(limit[a], np.abs(model.actuator_forcerange[a]).max() / gear)
    actuators = [model.actuator(a).name or f"actuator{a}" for a in range(nu)]
    bodies = [model.body(b).name or f"body{b}" for b in range(model.nbody)]
    return limit, actuators, bodies


def load_run(run_dir: str | os.PathLike) -> RunData:
    """Read a ``zmpwalk run`` directory for :func:`summary_figure`.

    Raises:
        UsageError: ``run_dir`` is not a directory, or lacks ``summary.json`` or
            ``timeseries.npz``, or they are unreadable or lack a key the figure needs.
    """
    out = Path(run_dir)
    if not out.is_dir():
        raise UsageError(f"{out}: not a directory (expected a `zmpwalk run` directory)")
    summary_path, ts_path = out / "summary.json", out / "timeseries.npz"
    for path in (summary_path, ts_path):
        if not path.is_file():
            raise UsageError(f"{path}: missing (expected a complete `zmpwalk run` directory)")
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError) as exc:
        raise UsageError(f"{summary_path}: unreadable JSON ({exc})") from None
    if not isinstance(summary, dict):
        raise UsageError(f"{summary_path}: expected a JSON object")
    try:
        with np.load(ts_path) as npz:
            ts = {k: npz[k] for k in npz.files}
    except (OSError, ValueError) as exc:
        raise UsageError(f"{ts_path}: unreadable ({exc})") from None
    missing = [k for k in _REQUIRED if k not in ts]
    if missing:
        raise UsageError(
            f"{ts_path}: lacks {', '.join(missing)} (a model-only reproduction? "
            "`zmpwalk plot` draws closed-loop runs)"
        )
    limit, actuators, bodies = None, (), ()
    if (out / "model.mjb").is_file():
        limit, actuators, bodies = _model_limits(out / "model.mjb")
        if len(limit) != ts["ctrl"].shape[1]:
            raise UsageError(
                f"{out / 'model.mjb'}: {len(limit)} actuators, but timeseries ctrl has "
                f"{ts['ctrl'].shape[1]} columns"
            )
    name = str(summary.get("scenario") or out.name)
    return RunData(name, summary, ts, limit, actuators, bodies, _plan_horizon(out))


def _plan_horizon(out: Path) -> float | None:
    """``planner.horizon`` [s] of the run's resolved scenario, None if absent or unreadable
    (the figure then leaves the plan's prediction out)."""
    import tomllib

    try:
        planner = tomllib.loads((out / "scenario.toml").read_text()).get("planner", {})
    except (OSError, ValueError):
        return None
    horizon = planner.get("horizon") if isinstance(planner, dict) else None
    return float(horizon) if isinstance(horizon, int | float) and horizon > 0 else None


def _running_median(values: np.ndarray, window: int) -> np.ndarray:
    """Median over ``window`` samples centred on each one (NaN-aware; edges use fewer)."""
    if len(values) < window or window < 2:
        return values.copy()
    half = window // 2
    padded = np.concatenate([np.full(half, np.nan), values, np.full(window - 1 - half, np.nan)])
    windows = np.lib.stride_tricks.sliding_window_view(padded, window)
    out = np.full(len(values), np.nan)
    some = np.isfinite(windows).any(axis=1)
    out[some] = np.nanmedian(windows[some], axis=1)
    return out


def push_intervals(t: np.ndarray, xfrc: np.ndarray) -> list[tuple[float, float, int, np.ndarray]]:
    """The pushes in an ``xfrc_applied`` series: maximal runs of ticks with a force on a body.

    Args:
        t: (K,) tick times [s].
        xfrc: (K, nbody, 6) applied force and torque per body [N, N·m].

    Returns:
        (start, end, body, peak force (3,) [N]) per push in time order; ``end`` is the
        time of the first tick without the force (or the last tick's time).
    """
    if len(t) == 0:
        return []
    active = np.any(xfrc[:, :, :3] != 0.0, axis=2)  # (K, nbody)
    pushes = []
    for body in np.flatnonzero(active.any(axis=0)):
        on = np.concatenate([[False], active[:, body], [False]])
        starts = np.flatnonzero(on[1:] & ~on[:-1])
        ends = np.flatnonzero(~on[1:] & on[:-1])  # first tick after the run
        for k0, k1 in zip(starts, ends, strict=True):
            force = xfrc[k0:k1, body, :3]
            peak = force[np.argmax(np.linalg.norm(force, axis=1))]
            end = t[k1] if k1 < len(t) else t[-1]
            pushes.append((float(t[k0]), float(end), int(body), peak))
    return sorted(pushes, key=lambda p: p[0])


def _stop_time(summary: Mapping[str, Any]) -> float | None:
    value = summary.get("stopped_at_time")
    return float(value) if isinstance(value, int | float) else None


def _closed(poly: np.ndarray) -> np.ndarray | None:
    poly = poly[np.isfinite(poly).all(axis=1)]
    if len(poly) == 0:
        return None
    return np.vstack([poly, poly[:1]]) if len(poly) >= 3 else poly


def _phase_ticks(ts: Mapping[str, np.ndarray]) -> np.ndarray:
    """One tick in the middle of each contact phase (a run of ticks with the same feet down);
    every 0.1 s when the run has no ``foot_phase``."""
    t = ts["t"]
    phase = ts.get("foot_phase")
    if phase is None or len(phase) != len(t):
        step = max(1, round(0.1 / np.median(np.diff(t)))) if len(t) > 1 else 1
        return np.arange(0, len(t), step)
    change = np.flatnonzero(np.any(phase[1:] != phase[:-1], axis=1)) + 1
    bounds = np.concatenate([[0], change, [len(t)]])
    return ((bounds[:-1] + bounds[1:]) // 2)[np.diff(bounds) > 0]


def _verdict(summary: Mapping[str, Any]) -> str:
    status = str(summary.get("status", "?"))
    verdict = "PASSED" if summary.get("passed") else "FAILED"
    failed = [n for n, c in (summary.get("criteria") or {}).items() if not c.get("passed")]
    what = {"ok": "ran to the end", "fell": "fell", "diverged": "diverged",
            "interrupted": "interrupted"}.get(status, status)  # fmt: skip
    stop = _stop_time(summary)
    if stop is not None and status != "ok":
        what += f" at t = {stop:.2f} s"
        reason = summary.get("reason")
        if isinstance(reason, str) and reason and status == "fell":
            what += f" ({reason})"
    text = f"{verdict}: {what}"
    if failed:
        shown = ", ".join(failed[:5]) + (f" and {len(failed) - 5} more" if len(failed) > 5 else "")
        text += f"\nfailed criteria: {shown}"
    elif not summary.get("criteria"):
        text += "; no criteria set"
    return text


def _headline(summary: Mapping[str, Any]) -> str:
    def num(key: str, scale: float, unit: str, digits: int = 3) -> str | None:
        value = summary.get(key)
        return None if not isinstance(value, int | float) else f"{value * scale:.{digits}g} {unit}"

    def criterion(word: str, fallback: str, label: str) -> tuple[str, str | None]:
        # the value the scenario's criteria judge (the console shows the same one), by its
        # criterion's name; without such a criterion the summary's headline metric
        criteria = summary.get("criteria") or {}
        name = next((n for n in criteria if word in n), None)
        value = None if name is None else criteria[name].get("value")
        if not isinstance(value, int | float):
            return label, num(fallback, 1e3, "mm")
        return name, f"{value * 1e3:.3g} mm"

    items = (
        ("distance", num("distance", 1.0, "m")),
        criterion("margin", "min_zmp_margin", "min ZMP margin"),
        criterion("rms", "zmp_tracking_rms", "ZMP tracking RMS"),
        ("solve median / p99", None),
        ("realtime factor", num("realtime_factor", 1.0, "×")),
    )
    parts = [f"{label} {text}" for label, text in items if text is not None]
    med, p99 = num("solver_time_median", 1e3, "ms"), num("solver_time_p99", 1e3, "ms")
    if med and p99:
        parts.insert(3, f"solve median {med}, p99 {p99}")
    return "   ·   ".join(parts)


def _mark_events(ax, pushes, stop: float | None) -> None:
    for start, end, _, _ in pushes:
        ax.axvspan(start, max(end, start + 1e-3), color=_PUSH, alpha=0.25, lw=0)
    if stop is not None:
        ax.axvline(stop, color=_STOP, lw=1.2, ls=(0, (4, 2)))


def _no_data(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")
    ax.set_yticks([])


def _support_extent(polygons: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    coord = polygons[:, :, axis]  # (K, P), NaN-padded
    empty = ~np.isfinite(coord).any(axis=1)
    lo = np.full(len(coord), np.nan)
    hi = np.full(len(coord), np.nan)
    lo[~empty] = np.nanmin(coord[~empty], axis=1)
    hi[~empty] = np.nanmax(coord[~empty], axis=1)
    return lo, hi


def summary_figure(run: RunData) -> Figure:
    """Draw the summary figure of ``run`` (see the module docstring); matplotlib only.

    Returns:
        The figure (Agg canvas; the caller saves or closes it).
    """
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Polygon

    ts, summary = run.ts, run.summary
    t = np.asarray(ts["t"], dtype=float)
    pushes = push_intervals(t, np.asarray(ts["xfrc_applied"]))
    stop = _stop_time(summary)
    if stop is None and summary.get("status") in ("fell", "diverged") and len(t):
        stop = float(t[-1])

    fig = Figure(figsize=(15, 11.5), layout="constrained")
    grid = fig.add_gridspec(4, 6, height_ratios=(1.35, 1, 1, 1))
    plan = fig.add_subplot(grid[0, :])
    zx = fig.add_subplot(grid[1, :3])
    zy = fig.add_subplot(grid[1, 3:], sharex=zx)
    com = fig.add_subplot(grid[2, :3], sharex=zx)
    tau = fig.add_subplot(grid[2, 3:], sharex=zx)
    solve = fig.add_subplot(grid[3, :3], sharex=zx)
    resid = fig.add_subplot(grid[3, 3:], sharex=zx)

    # plan view -------------------------------------------------------------------------
    polygons = np.asarray(ts["support_polygon"], dtype=float)
    phase = ts.get("foot_phase")
    n_feet = phase.shape[1] if phase is not None and phase.ndim == 2 else 0
    drawn = set()
    for k in _phase_ticks(ts):
        outline = _closed(polygons[k])
        if outline is None:
            continue
        # phases on half the feet or fewer (single support, a trot diagonal) filled; more
        # feet down (double support) outlined only, so the footholds stay readable
        down = int(np.count_nonzero(phase[k])) if n_feet else 0
        if n_feet and down == 0:  # no foot down by the debounced phase: a start-up transient
            continue
        few = n_feet == 0 or down <= n_feet // 2
        if len(outline) >= 4:
            plan.add_patch(Polygon(outline[:-1], closed=True, facecolor="0.85" if few else "none",
                                   edgecolor="0.4" if few else "0.6", lw=0.8,
                                   ls="-" if few else "--", zorder=1))  # fmt: skip
        else:  # a segment (point feet on a diagonal) or a single point
            plan.plot(outline[:, 0], outline[:, 1], color="0.45" if few else "0.7", lw=1.6,
                      ls="-" if few else "--", marker="o", ms=3, zorder=1)  # fmt: skip
        drawn.add(few)
    zmp_ref, zmp = np.asarray(ts["zmp_ref"], float), np.asarray(ts["zmp_measured"], float)
    cog, cog_ref = np.asarray(ts["cog"], float), np.asarray(ts["cog_ref"], float)
    com_has_ref = bool(np.nanmax(np.abs(cog - cog_ref), initial=0.0) > 1e-9)
    if com_has_ref:  # (an RHC re-planning from the measured CoM logs that as its reference)
        plan.plot(*cog_ref[:, :2].T, color=_COM, lw=1.0, ls="--", zorder=2)
    plan.plot(*cog[:, :2].T, color=_COM, lw=1.4, zorder=2)
    plan.plot(*zmp[:, :2].T, color=_MEASURED, lw=0.8, alpha=0.85, zorder=3)
    plan.plot(*zmp_ref[:, :2].T, color=_REF, lw=1.3, zorder=4)
    arrow = {"arrowstyle": "-|>", "color": _PUSH, "lw": 2.0}
    for start, _, _, peak in pushes:
        k = min(np.searchsorted(t, start), len(t) - 1)
        xy = cog[k, :2]
        scale = 0.002  # [m per N] push arrow length on the ground
        plan.annotate("", xy=xy + scale * peak[:2], xytext=xy, arrowprops=arrow, zorder=5)
    if stop is not None and len(t):
        k = min(np.searchsorted(t, stop), len(t) - 1)
        plan.plot(*cog[k, :2], marker="X", ms=11, color=_STOP, zorder=6, ls="none")
    finite = np.concatenate([a[np.isfinite(a).all(axis=1)] for a in
                             (zmp_ref, cog[:, :2], polygons.reshape(-1, 2))])  # fmt: skip
    if len(finite):
        lo, hi = finite.min(axis=0), finite.max(axis=0)
        pad = 0.05 * max(hi - lo) + 0.02
        plan.set_xlim(lo[0] - pad, hi[0] + pad)
        plan.set_ylim(lo[1] - pad, hi[1] + pad)
        # equal scales unless the walk is so long and narrow that its sway would vanish
        if (hi[0] - lo[0] + 2 * pad) <= 9.0 * (hi[1] - lo[1] + 2 * pad):
            plan.set_aspect("equal", adjustable="box")
    plan.set_xlabel("x [m]")
    plan.set_ylabel("y [m]")
    plan.set_title("plan view (world frame): support polygon once per contact phase", fontsize=10)
    handles = [
        Line2D([], [], color=_REF, lw=1.3, label="ZMP reference"),
        Line2D([], [], color=_MEASURED, lw=0.8, label="ZMP measured (contact forces)"),
        Line2D([], [], color=_COM, lw=1.4, label="CoM"),
    ]
    if com_has_ref:
        handles.append(Line2D([], [], color=_COM, lw=1.0, ls="--", label="CoM reference"))
    if True in drawn:
        handles.append(Patch(facecolor="0.85", edgecolor="0.4", label="support (fewest feet)"))
    if False in drawn:
        handles.append(Patch(facecolor="none", edgecolor="0.6", ls="--",
                             label="support (more feet down)"))  # fmt: skip
    if pushes:
        handles.append(Line2D([], [], color=_PUSH, lw=2.0, marker=">",
                              label="push (arrow 2 mm/N, at the CoM)"))  # fmt: skip
    if stop is not None:
        handles.append(Line2D([], [], color=_STOP, marker="X", ls="none", label="run stopped"))
    plan.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)

    # ZMP against time, with the support's extent -----------------------------------------
    for ax, i, axis in ((zx, 0, "x"), (zy, 1, "y")):
        lo, hi = _support_extent(polygons, i)
        ax.fill_between(t, lo, hi, color="0.85", lw=0, label="support polygon extent")
        ax.plot(t, zmp_ref[:, i], color=_REF, lw=1.2, label="reference")
        ax.plot(t, zmp[:, i], color=_MEASURED, lw=0.8, label="measured")
        _mark_events(ax, pushes, stop)
        ax.set_ylabel(f"ZMP {axis} [m]")
        ax.set_title(f"ZMP {axis} and the support polygon's {axis} extent", fontsize=10)
    zx.legend(loc="upper left", fontsize=8)

    # CoM against its reference: the RHC's own plan ----------------------------------------
    com.plot(t, cog[:, 1], color=_COM, lw=1.4, label="CoM measured")
    if com_has_ref:
        com.plot(t, cog_ref[:, 1], color=_COM, lw=1.0, ls="--", label="CoM reference")
    plan_t, plan_com = ts.get("horizon_t"), ts.get("horizon_com")
    has_plan = run.plan_horizon is not None and plan_t is not None and plan_com is not None
    if has_plan:
        n_div = plan_com.shape[1] - 1
        nodes = np.linspace(0.0, run.plan_horizon, n_div + 1)
        ahead = nodes <= 0.3 + 1e-9  # the first 0.3 s of each plan
        every = max(1, round(0.1 / np.median(np.diff(plan_t)))) if len(plan_t) > 1 else 1
        for j in range(0, len(plan_t), every):
            com.plot(plan_t[j] + nodes[ahead], plan_com[j, ahead, 1], color="k", lw=0.7,
                     ls=(0, (2, 1.5)), alpha=0.7)  # fmt: skip
        com.plot([], [], color="k", lw=0.7, ls=(0, (2, 1.5)),
                 label="RHC plan (from every 0.1 s, its first 0.3 s)")  # fmt: skip
    _mark_events(com, pushes, stop)
    com.set_ylabel("CoM y [m]")
    against = "the RHC's planned CoM" if has_plan else "its reference"
    com.set_title(f"lateral CoM: measured vs {against}", fontsize=10)
    com.legend(loc="upper left", fontsize=8, ncols=2)

    # joint torques against their limits -----------------------------------------------------
    ctrl = np.asarray(ts["ctrl"], dtype=float)
    if run.ctrl_limit is not None and ctrl.size:
        limit = np.where(np.isfinite(run.ctrl_limit), run.ctrl_limit, np.nan)
        usage = 100.0 * ctrl / limit  # (K, nu) [% of limit]
        peak = np.nanmax(np.abs(usage), axis=0) if len(t) else np.zeros(ctrl.shape[1])
        peak = np.nan_to_num(peak, nan=-1.0)
        top = list(np.argsort(peak)[::-1][: min(3, len(peak))])
        for a in range(ctrl.shape[1]):
            if a not in top:
                tau.plot(t, usage[:, a], color="0.7", lw=0.6)
        for rank, a in enumerate(top):
            name = run.actuator_names[a] if a < len(run.actuator_names) else f"ctrl{a}"
            tau.plot(t, usage[:, a], color=_AXES[rank], lw=1.0,
                     label=f"{name} (limit {run.ctrl_limit[a]:.4g} N·m)")  # fmt: skip
        tau.plot([], [], color="0.7", lw=0.6, label="other joints")
        tau.axhline(100.0, color="k", ls="--", lw=0.9, label="actuator limit (±)")
        tau.axhline(-100.0, color="k", ls="--", lw=0.9)
        tau.set_ylim(-110, 150)  # room above the limit for the legend
        tau.set_ylabel("torque / limit [%]")
        tau.legend(loc="upper left", fontsize=7, ncols=3)
    else:
        tau.plot(t, ctrl, lw=0.6)
        tau.set_ylabel("commanded torque [N·m]")
        tau.text(0.5, 0.9, "no model.mjb: limits unknown", transform=tau.transAxes,
                 ha="center", fontsize=8)  # fmt: skip
    _mark_events(tau, pushes, stop)
    tau.set_title("commanded joint torques (the 3 nearest their limits in colour)", fontsize=10)

    # solver ---------------------------------------------------------------------------------
    time_ms = 1e3 * np.asarray(ts["solver_time"], dtype=float)
    ok = np.isfinite(time_ms) & (time_ms > 0)
    window = max(1, round(0.1 / np.median(np.diff(t)))) if len(t) > 1 else 1
    solve.plot(t[ok], time_ms[ok], color="0.6", lw=0.4, label="per update")
    solve.plot(t, _running_median(np.where(ok, time_ms, np.nan), window), color="k", lw=1.2,
               label="0.1 s running median")  # fmt: skip
    for key, style, label in (("solver_time_median", "-", "median"),
                              ("solver_time_p99", "--", "99th percentile")):  # fmt: skip
        value = summary.get(key)
        if isinstance(value, int | float) and value > 0:
            solve.axhline(1e3 * value, color="tab:purple", ls=style, lw=1.0,
                          label=f"{label} {1e3 * value:.3g} ms")  # fmt: skip
    if ok.any():
        solve.set_yscale("log")
    else:
        _no_data(solve, "no receding-horizon solver in this run")
    _mark_events(solve, pushes, stop)
    solve.set_ylabel("solve time [ms]")
    solve.set_xlabel("t [s]")
    solve.set_title("RHC solve time per control tick (log)", fontsize=10)
    if solve.get_yscale() == "log":
        solve.legend(loc="upper right", fontsize=8, ncols=2)

    residual = np.asarray(ts["opt_error"], dtype=float)
    ok = np.isfinite(residual) & (residual > 0)
    resid.plot(t[ok], residual[ok], color="tab:brown", lw=0.4, alpha=0.5,
               label="CoM/ZMP RHC, per update")  # fmt: skip
    resid.plot(t, _running_median(np.where(ok, residual, np.nan), window), color="tab:brown",
               lw=1.4, label="CoM/ZMP RHC, 0.1 s running median")  # fmt: skip
    swing = ts.get("swing_opt_error")
    if swing is not None:
        swing = np.asarray(swing, dtype=float)
        on = np.isfinite(swing) & (swing > 0)
        if on.any():
            resid.plot(t[on], swing[on], color="tab:cyan", lw=0.5, alpha=0.8,
                       label="swing-leg RHC, per update")  # fmt: skip
    if ok.any():
        resid.set_yscale("log")
        # a swing's first update can be converged to rounding (1e-15): a floor two decades
        # under the main RHC's 1st percentile keeps its typical range readable
        floor = 1e-2 * np.percentile(residual[ok], 1)
        resid.set_ylim(bottom=max(floor, resid.get_ylim()[0]))
    else:
        _no_data(resid, "no receding-horizon solver in this run")
    _mark_events(resid, pushes, stop)
    resid.set_ylabel("optimality residual ‖F‖ [–]")
    resid.set_xlabel("t [s]")
    resid.set_title("optimality residual of the RHC after each update (log)", fontsize=10)
    if resid.get_yscale() == "log":
        resid.legend(loc="lower left", fontsize=8, ncols=2)

    if len(t):
        zx.set_xlim(t[0], t[-1])
    for ax in (zx, zy, com, tau, solve, resid):
        ax.grid(alpha=0.3, lw=0.5)
    plan.grid(alpha=0.3, lw=0.5)

    # shared marks, named once
    events = []
    if pushes:
        names = sorted({run.body_names[b] if b < len(run.body_names) else f"body {b}"
                        for _, _, b, _ in pushes})  # fmt: skip
        events.append(Patch(color=_PUSH, alpha=0.25, label=f"push on {', '.join(names)}"))
    if stop is not None:
        events.append(Line2D([], [], color=_STOP, ls=(0, (4, 2)), label="run stopped"))
    if events:
        fig.legend(handles=events, loc="lower center", ncols=len(events), fontsize=9,
                   bbox_to_anchor=(0.5, -0.005), frameon=False)  # fmt: skip
    duration = summary.get("simulated_time")
    robot = summary.get("robot")
    about = ", ".join(
        p for p in (str(robot) if robot else "",
                    f"{duration:.3g} s simulated" if isinstance(duration, int | float) else "")
        if p
    )  # fmt: skip
    fig.suptitle(
        f"{run.name}{f' ({about})' if about else ''} — {_verdict(summary)}\n"
        f"{_headline(summary)}",
        fontsize=12,
    )
    return fig


def write_summary_figure(
    run_dir: str | os.PathLike, out: str | os.PathLike | None = None, *, dpi: int = 100
) -> Path:
    """Draw a run directory's summary figure and save it as PNG.

    Args:
        run_dir: A ``zmpwalk run`` directory.
        out: The PNG to write (default ``run_dir/summary.png``).
        dpi: Resolution; the figure is 15 × 11.5 in.

    Returns:
        The path written.

    Raises:
        UsageError: The run directory is missing or incomplete (see :func:`load_run`).
    """
    run = load_run(run_dir)
    path = Path(out) if out is not None else Path(run_dir) / FIGURE_FILE
    if not path.parent.is_dir():
        raise UsageError(f"{path}: its directory does not exist")
    fig = summary_figure(run)
    # a temporary name in the same directory, renamed into place: never a half-written PNG
    tmp = path.with_name(f".{path.name}.part")
    try:
        fig.savefig(tmp, format="png", dpi=dpi)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
