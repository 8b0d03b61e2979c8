"""The registry of pass criteria a scenario can set thresholds on.

A scenario's ``[criteria]`` table maps criterion names to thresholds; the simulation computes a
value per criterion (see ``zmpwalk.metrics``) and :func:`evaluate` compares the two. A ``max``
criterion passes when ``value <= threshold``, a ``min`` criterion when ``value >= threshold``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal


@dataclass(frozen=True)
class Criterion:
    """One pass criterion.

    Attributes:
        name: Key in a scenario's ``[criteria]`` table and in ``summary.json``.
        kind: ``"max"`` (the value must not exceed the threshold) or ``"min"`` (must not fall
            below it).
        unit: Unit of value and threshold.
        doc: What the value measures.
    """

    name: str
    kind: Literal["min", "max"]
    unit: str
    doc: str

    def passes(self, value: float, threshold: float) -> bool:
        """Whether ``value`` satisfies ``threshold``; a NaN value never does."""
        if math.isnan(value):
            return False
        return value <= threshold if self.kind == "max" else value >= threshold


_ALL = (
    Criterion(
        "max_weight_error",
        "max",
        "relative",
        "|Σf_z − m g| / (m g), worst tick after settling",
    ),
    Criterion(
        "max_zmp_com_distance",
        "max",
        "m",
        "measured ZMP to CoM ground projection, worst tick after settling",
    ),
    Criterion(
        "max_wbd_zmp_error",
        "max",
        "m",
        "whole-body-dynamics ZMP vs measured CoP, worst tick",
    ),
    Criterion("max_tilt_deg", "max", "deg", "trunk tilt from upright, worst tick"),
    Criterion(
        "min_zmp_margin",
        "min",
        "m",
        "signed distance of the measured ZMP to the support polygon boundary, worst tick",
    ),
    Criterion("min_base_height", "min", "m", "lowest floating-base height above the ground"),
    Criterion(
        "min_forward_speed",
        "min",
        "m/s",
        "mean forward speed of the CoM along the initial heading",
    ),
    Criterion(
        "max_lateral_drift",
        "max",
        "m",
        "final lateral CoM offset from the planned path",
    ),
    Criterion(
        "max_heading_drift_deg",
        "max",
        "deg",
        "final heading error against the planned heading",
    ),
    Criterion(
        "max_saturation_fraction",
        "max",
        "fraction of ticks",
        "fraction of control ticks with at least one saturated motor",
    ),
    Criterion(
        "max_zmp_tracking_rms",
        "max",
        "m",
        "RMS of measured ZMP minus reference ZMP over ticks with contact",
    ),
    Criterion("min_touchdowns", "min", "count", "number of measured foot touchdowns"),
    Criterion(
        "min_ss_zmp_margin_p1",
        "min",
        "m",
        "1st percentile of the measured-ZMP margin over single-support ticks (ticks within "
        "20 ms of a touchdown or lift-off excluded): ≥ x on 99 % of them",
    ),
    Criterion(
        "min_ss_ref_inside_fraction",
        "min",
        "fraction of ticks",
        "single-support ticks (20 ms around contact changes excluded) whose reference ZMP lies "
        "inside the measured support polygon",
    ),
    Criterion(
        "max_ss_zmp_tracking_rms",
        "max",
        "m",
        "RMS of measured minus reference ZMP over single-support ticks (20 ms around contact "
        "changes excluded)",
    ),
    Criterion("max_drift", "max", "m", "CoM ground travel from the first to the last tick"),
    Criterion(
        "min_lateral_speed",
        "min",
        "m/s",
        "mean sideways speed of the CoM (world y), in the direction of the walk's lateral steps",
    ),
    Criterion(
        "min_heading_change_deg",
        "min",
        "deg",
        "trunk heading change from the first to the last tick, in the direction of the turn",
    ),
    Criterion(
        "min_zmp_side_changes",
        "min",
        "count",
        "times the measured ZMP moves from over one foot to over the other (biped: past a "
        "quarter of the way from the feet's midpoint to each foot's centre)",
    ),
    Criterion(
        "max_stance_slip",
        "max",
        "m",
        "largest horizontal travel of a foot during one of its stance phases",
    ),
)
# the quadruped's (zmpwalk.quadruped.gait_metrics)
_ALL += (
    Criterion(
        "min_on_time_touchdown_fraction",
        "min",
        "fraction",
        "swings whose foot touched down no earlier than 30 ms before its schedule",
    ),
    Criterion(
        "min_diagonal_ref_on_segment_fraction",
        "min",
        "fraction",
        "diagonal-support ticks with the reference ZMP within 1 cm of the measured segment",
    ),
    Criterion(
        "max_diagonal_zmp_tracking_rms",
        "max",
        "m",
        "RMS(measured − reference ZMP) over diagonal-support ticks",
    ),
    Criterion(
        "min_3foot_zmp_margin_p1",
        "min",
        "m",
        "measured-ZMP margin in three-foot support, 1st percentile",
    ),
)

CRITERIA: Mapping[str, Criterion] = MappingProxyType({c.name: c for c in _ALL})
"""Every criterion a scenario may name, by name."""


def evaluate(
    values: Mapping[str, float], thresholds: Mapping[str, float]
) -> dict[str, dict[str, float | bool | None]]:
    """Compare measured values against a scenario's thresholds.

    Args:
        values: Measured value per criterion name (missing names are allowed).
        thresholds: Threshold per criterion name; every name must be in :data:`CRITERIA`.

    Returns:
        ``{name: {"value", "threshold", "passed"}}`` for every thresholded criterion. A value
        that is missing or NaN fails and is reported as ``None`` (``null`` in JSON).

    Raises:
        KeyError: A threshold names an unknown criterion.
    """
    report: dict[str, dict[str, float | bool | None]] = {}
    for name, threshold in thresholds.items():
        if name not in CRITERIA:
            raise KeyError(f"unknown criterion {name!r}: allowed are {', '.join(CRITERIA)}")
        raw = values.get(name)
        value = None if raw is None or math.isnan(float(raw)) else float(raw)
        passed = value is not None and CRITERIA[name].passes(value, float(threshold))
        report[name] = {"value": value, "threshold": float(threshold), "passed": passed}
    return report
