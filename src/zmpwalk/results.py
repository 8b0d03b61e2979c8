"""What a closed-loop run returns: status, JSON summary and per-tick arrays."""

from __future__ import annotations

import enum
import importlib.metadata
import math
import platform
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from zmpwalk.criteria import evaluate

if TYPE_CHECKING:
    from zmpwalk.scenario import Scenario

__all__ = ["HEADLINE_KEYS", "RunResult", "RunStatus", "json_safe", "make_summary", "versions"]


class RunStatus(enum.Enum):
    """How a run ended."""

    OK = "ok"  # ran to the end of the scenario
    FELL = "fell"  # the robot fell (base too low or trunk tilted over)
    DIVERGED = "diverged"  # the solver or the physics produced non-finite values
    INTERRUPTED = "interrupted"  # stopped by the user (Ctrl-C) before the end


HEADLINE_KEYS = (
    "distance",
    "min_zmp_margin",
    "zmp_tracking_rms",
    "realtime_factor",
    "solver_time_median",
    "solver_time_p99",
)
"""Scalars every ``summary.json`` carries at the top level (``null`` when not measured)."""

_FIXED = ("passed", "status", "scenario", "criteria", "metrics", "versions")


@dataclass(frozen=True)
class RunResult:
    """Result of one closed-loop run.

    Attributes:
        status: How the run ended.
        summary: JSON-able summary (see :func:`make_summary`, README).
        timeseries: Per-control-tick arrays, keys as in ``timeseries.npz`` (README).
        model: The compiled ``mujoco.MjModel`` actually simulated, or None.
        robot: The resolved robot description as ``robot.json`` stores it
            (:meth:`~zmpwalk.robot_description.RobotDescription.to_json`), or None.
    """

    status: RunStatus
    summary: dict[str, Any]
    timeseries: Mapping[str, np.ndarray] = field(default_factory=lambda: MappingProxyType({}))
    model: object | None = None
    robot: Mapping[str, Any] | None = None

    @property
    def passed(self) -> bool:
        """Whether the run ended ``ok`` and met every criterion of its scenario."""
        return bool(self.summary.get("passed", False))


def json_safe(value: Any) -> Any:
    """``value`` with numpy types made plain and NaN/inf replaced by None (JSON ``null``)."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, enum.Enum):
        return json_safe(value.value)
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def versions() -> dict[str, str | None]:
    """Versions of Python and of the packages a result depends on (None if not installed)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("zmpwalk", "numpy", "mujoco", "rerun-sdk"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def make_summary(
    status: RunStatus,
    scenario: Scenario,
    metric_values: Mapping[str, float],
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``summary.json`` of a run (README).

    Args:
        status: How the run ended.
        scenario: The scenario run; its ``criteria`` are evaluated.
        metric_values: Measured values by name: criterion values (``zmpwalk.criteria``) and the
            headline scalars of :data:`HEADLINE_KEYS`.
        extra: More JSON-able entries merged at the top level; a headline scalar missing from
            ``metric_values`` is taken from here. It may not redefine ``passed``, ``status``,
            ``criteria``, ``versions``, ``scenario`` or ``metrics``.

    Returns:
        ``passed`` (status ok and every criterion passed), ``status``, ``scenario``,
        ``criteria`` ({name: {value, threshold, passed}}), the headline scalars, ``metrics``
        (every measured value), ``versions`` and ``extra``. NaN and inf become None.
    """
    extra = dict(extra or {})
    clash = [k for k in extra if k in _FIXED]
    if clash:
        raise ValueError(f"extra may not redefine summary keys {clash}")
    criteria = evaluate(metric_values, scenario.criteria)
    passed = status is RunStatus.OK and all(c["passed"] for c in criteria.values())
    summary: dict[str, Any] = {
        "passed": passed,
        "status": status.value,
        "scenario": scenario.name,
        "criteria": criteria,
    }
    for key in HEADLINE_KEYS:
        from_extra = extra.pop(key, None)
        summary[key] = metric_values.get(key, from_extra)
    summary["metrics"] = dict(metric_values)
    summary.update(extra)
    summary["versions"] = versions()
    return json_safe(summary)
