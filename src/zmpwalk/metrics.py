"""Metric values of a run, from its per-tick arrays (numpy only).

Every value is named as in :data:`zmpwalk.criteria.CRITERIA` (plus the headline scalars of
``summary.json``) so a scenario's ``[criteria]`` can threshold it. "Worst tick after settling"
values ignore the first ``settle_time`` seconds, where the robot lands from its perturbed
initial state; a value that cannot be measured (no tick after settling, no contact) is NaN,
which fails any criterion set on it.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping

import numpy as np

__all__ = ["SETTLE_TIME", "TOUCHDOWN_DEBOUNCE", "debounce", "run_metrics"]

SETTLE_TIME = 0.5
"""[s] transient after the start excluded from the "after settling" metrics."""

TOUCHDOWN_DEBOUNCE = 0.04
"""[s] a contact phase change counts once it has lasted this long (docs/method.md §6)."""


def _nanmax(x: np.ndarray) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.nanmax(x)) if x.size and np.any(np.isfinite(x)) else math.nan


def _nanmin(x: np.ndarray) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.nanmin(x)) if x.size and np.any(np.isfinite(x)) else math.nan


def _nanquantile(x: np.ndarray, q: float) -> float:
    x = x[np.isfinite(x)]
    return float(np.quantile(x, q)) if x.size else math.nan


def debounce(state: np.ndarray, n: int) -> np.ndarray:
    """Debounced boolean phases: a change is accepted once it has held for ``n`` samples.

    Args:
        state: (K, m) raw booleans (e.g. per-foot contact).
        n: Samples a new value must persist.

    Returns:
        (K, m) debounced booleans, starting from the first raw row.
    """
    raw = np.asarray(state, dtype=bool)
    out = np.zeros_like(raw)
    if len(raw) == 0:
        return out
    current = raw[0].copy()
    run = np.zeros(raw.shape[1], dtype=int)
    for k in range(len(raw)):
        differs = raw[k] != current
        run = np.where(differs, run + 1, 0)
        flip = run >= max(n, 1)
        current = np.where(flip, raw[k], current)
        run[flip] = 0
        out[k] = current
    return out


CONTACT_CHANGE_EXCLUSION = 0.02  # [s] ticks this close to a touchdown or lift-off are excluded


def _single_support_metrics(ts: Mapping[str, np.ndarray], period: float) -> dict[str, float]:
    """The single-support ZMP numbers and the stance slip (see :func:`run_metrics`)."""
    from zmpwalk.geometry import signed_margin

    phases = debounce(ts["foot_contact"], max(1, round(TOUCHDOWN_DEBOUNCE / period)))
    out: dict[str, float] = {}
    change = np.flatnonzero(np.any(phases[1:] != phases[:-1], axis=1)) + 1
    near = np.zeros(len(phases), dtype=bool)
    w = round(CONTACT_CHANGE_EXCLUSION / period)
    for i in change:
        near[max(0, i - w) : i + w + 1] = True
    single = (phases.sum(axis=1) == 1) & ~near
    single &= np.isfinite(np.asarray(ts["zmp_margin"], dtype=float))
    if single.any():
        margin = np.asarray(ts["zmp_margin"], dtype=float)[single]
        out["min_ss_zmp_margin_p1"] = float(np.percentile(margin, 1))
        zmp = np.asarray(ts["zmp_measured"])[single]
        ref = np.asarray(ts["zmp_ref"])[single]
        err = np.linalg.norm(zmp - ref, axis=1)
        out["max_ss_zmp_tracking_rms"] = float(np.sqrt(np.mean(err**2)))
        if "foot_position" in ts:  # the seed's sole-design index (§3.4.1), measured
            feet = np.asarray(ts["foot_position"])[single][:, :, :2]
            stance = np.argmax(phases[single], axis=1)
            rel = zmp - feet[np.arange(len(stance)), stance]
            # on one foot as measured too: the debounced phases call single support the
            # first ~40 ms after a touchdown, where both feet carry the robot and the ZMP is
            # between them (they made a 0.065 m sole "need" 0.113 m)
            alone = np.asarray(ts["foot_contact"])[single].sum(axis=1) == 1
            ok = np.isfinite(rel).all(axis=1) & alone
            if ok.any():
                # 99 % of the ticks, like the margin criterion (the last 1 % are the
                # instants a CoP is pinned at its sole's edge); world axes: straight walks
                need = 2.0 * np.percentile(np.abs(rel[ok]), 99, axis=0)
                out["zmp_sway_sole_length"] = float(need[0])
                out["zmp_sway_sole_width"] = float(need[1])
        if "support_polygon" in ts:
            polys = np.asarray(ts["support_polygon"])[single]
            inside = [
                signed_margin(r, p[np.isfinite(p).all(axis=1)]) >= 0.0
                for r, p in zip(ref, polys, strict=True)
            ]
            out["min_ss_ref_inside_fraction"] = float(np.mean(inside))
    else:
        out["min_ss_zmp_margin_p1"] = math.nan
        out["max_ss_zmp_tracking_rms"] = math.nan
        out["min_ss_ref_inside_fraction"] = math.nan
    if "foot_position" in ts:
        feet = np.asarray(ts["foot_position"])
        slip = 0.0
        for k in range(feet.shape[1]):
            on = phases[:, k]
            edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                xy = feet[a:b, k, :2]
                slip = max(slip, float(np.max(np.linalg.norm(xy - xy[0], axis=1))))
        out["max_stance_slip"] = slip
    return out


def _side_changes(ts: Mapping[str, np.ndarray]) -> int:
    """Alternations of the measured ZMP between over-the-left and over-the-right foot."""
    feet = np.asarray(ts["foot_position"])[:, :, :2]
    zmp = np.asarray(ts["zmp_measured"], dtype=float)
    axis = feet[:, 0] - feet[:, 1]  # right → left (foot order: left, right)
    mid = 0.5 * (feet[:, 0] + feet[:, 1])
    s = np.einsum("ij,ij->i", zmp - mid, axis) / np.maximum(
        np.einsum("ij,ij->i", axis, axis), 1e-12
    )
    side, changes = 0, 0
    for v in s:
        new = 1 if v > 0.25 else -1 if v < -0.25 else 0
        if new and new != side:
            changes += side != 0
            side = new
    return changes


def run_metrics(
    ts: Mapping[str, np.ndarray],
    *,
    mass: float,
    gravity: float = 9.81,
    settle_time: float = SETTLE_TIME,
) -> dict[str, float]:
    """Criterion values and headline scalars of one run.

    Args:
        ts: The run's arrays (keys of ``timeseries.npz``: ``t``, ``cog``, ``zmp_measured``,
            ``zmp_ref``, ``zmp_wbd``, ``zmp_margin``, ``contact_force_total``, ``base_height``,
            ``trunk_tilt`` [deg], ``saturation``, ``foot_contact``, ``solver_time``, ``qpos``).
        mass: Robot mass m [kg].
        gravity: |g| [m/s²].
        settle_time: [s] excluded from the start for the "after settling" values.

    Returns:
        ``max_weight_error`` (|Σf_z − m g| / (m g)), ``max_zmp_com_distance`` [m] (measured ZMP
        to the CoM's ground projection), ``max_wbd_zmp_error`` [m] (whole-body ZMP vs CoP),
        ``min_zmp_margin`` [m], ``zmp_tracking_rms`` (= ``max_zmp_tracking_rms``) [m]: all after
        settling; ``max_tilt_deg``, ``min_base_height`` [m], ``max_saturation_fraction``
        (fraction of ticks with a saturated motor), ``distance`` [m] (CoM ground travel, first to
        last tick), ``min_forward_speed`` [m/s], ``max_lateral_drift`` [m], ``min_touchdowns``,
        ``solver_time_median`` and ``solver_time_p99`` [s] (NaN without a solver): all ticks;
        over single-support ticks (debounced phases, ticks within 20 ms of a contact change
        excluded): ``min_ss_zmp_margin_p1`` [m], ``max_ss_zmp_tracking_rms`` [m],
        ``min_ss_ref_inside_fraction``; ``zmp_sway_sole_length`` and ``_width`` [m] (twice the
        measured ZMP's distance from the stance sole's centre that 99 % of the ticks stay
        within, world axes, over those ticks with one foot in contact as measured too: the
        sole the sway needs, the seed's §3.4.1 index);
        ``max_stance_slip`` [m] (needs ``foot_position``).
    """
    t = np.asarray(ts["t"], dtype=float)
    out: dict[str, float] = {}
    if len(t) == 0:
        return {}
    late = t >= t[0] + settle_time
    weight = mass * gravity
    fz = np.asarray(ts["contact_force_total"])[:, 2]
    out["max_weight_error"] = _nanmax(np.abs(fz[late] - weight) / weight)
    zmp = np.asarray(ts["zmp_measured"])
    cog = np.asarray(ts["cog"])
    out["max_zmp_com_distance"] = _nanmax(np.linalg.norm(zmp[late] - cog[late, :2], axis=1))
    if "zmp_wbd" in ts:
        wbd = np.asarray(ts["zmp_wbd"])
        out["max_wbd_zmp_error"] = _nanmax(np.linalg.norm(wbd[late] - zmp[late], axis=1))
    out["min_zmp_margin"] = _nanmin(np.asarray(ts["zmp_margin"])[late])
    err = np.linalg.norm(zmp[late] - np.asarray(ts["zmp_ref"])[late], axis=1)
    err = err[np.isfinite(err)]
    rms = float(np.sqrt(np.mean(err**2))) if err.size else math.nan
    out["zmp_tracking_rms"] = rms
    out["max_zmp_tracking_rms"] = rms
    if "trunk_tilt" in ts:
        out["max_tilt_deg"] = _nanmax(np.asarray(ts["trunk_tilt"]))
    if "base_height" in ts:
        out["min_base_height"] = _nanmin(np.asarray(ts["base_height"]))
    if "saturation" in ts:
        out["max_saturation_fraction"] = float(np.mean(np.asarray(ts["saturation"]) > 0))
    travel = cog[-1, :2] - cog[0, :2]
    out["distance"] = float(np.linalg.norm(travel))
    span = t[-1] - t[0]
    out["min_forward_speed"] = float(travel[0] / span) if span > 0 else math.nan
    out["max_lateral_drift"] = float(abs(travel[1]))
    out["max_drift"] = out["distance"]
    out["min_lateral_speed"] = float(abs(travel[1]) / span) if span > 0 else math.nan
    if "trunk_yaw" in ts:
        yaw = np.unwrap(np.asarray(ts["trunk_yaw"], dtype=float))
        out["min_heading_change_deg"] = float(abs(math.degrees(yaw[-1] - yaw[0])))
    if "foot_position" in ts and np.asarray(ts["foot_position"]).shape[1] == 2:
        out["min_zmp_side_changes"] = float(_side_changes(ts))
    if "foot_contact" in ts and len(t) > 1:
        n = max(1, round(TOUCHDOWN_DEBOUNCE / (t[1] - t[0])))
        phases = debounce(ts["foot_contact"], n)
        out["min_touchdowns"] = float(np.sum(phases[1:] & ~phases[:-1]))
    if "foot_contact" in ts and len(t) > 1:
        out.update(_single_support_metrics(ts, float(t[1] - t[0])))
    solver = np.asarray(ts.get("solver_time", np.full(len(t), np.nan)), dtype=float)
    out["solver_time_median"] = _nanquantile(solver, 0.5)
    out["solver_time_p99"] = _nanquantile(solver, 0.99)
    return out
