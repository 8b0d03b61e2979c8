"""Gait schedule: footstep plan, contact phases and the ZMP targets they imply (pure numpy).

A biped walk of n steps starts and ends in double support with the feet side by side:

    [start: double support, start_delay + double_support]
    step 1 (right foot swings, left supports): single support, then double support
    step 2 (left swings) ...
    step n, then a closing step that brings the last swing foot beside the other one,
    [end: double support, the ZMP returns between the feet]

Footstep i is placed in the heading frame of step i (heading ψ_i = i · turn): the swing foot
lands at the stance foot + R(ψ_i) (step_length, ±step_width + lateral_step). The ZMP target
sits at the stance sole's centre in single support and moves linearly from sole to sole in
double support (the seed's Fig. 9: "the ZMP transitions in these planes"); it rests between the
feet for start_delay at the start and at the end.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from zmpwalk.errors import ScenarioError

__all__ = ["BipedGait", "Footstep", "Phase", "Side", "SupportPhase", "plan_biped_walk"]


class Side(enum.Enum):
    LEFT = "left"
    RIGHT = "right"

    @property
    def other(self) -> Side:
        return Side.RIGHT if self is Side.LEFT else Side.LEFT


class SupportPhase(enum.Enum):
    DOUBLE = "double"
    LEFT = "left"  # single support on the left foot (the right one swings)
    RIGHT = "right"


@dataclass(frozen=True)
class Footstep:
    """Where a foot stands: sole centre on the ground [m] and heading [rad]."""

    side: Side
    position: tuple[float, float]
    yaw: float


@dataclass(frozen=True)
class Phase:
    """One contact phase on [start, end) [s].

    In single support, ``swing_from``/``swing_to`` are the swing foot's lift-off and touchdown
    footsteps; in double support both feet stand on ``left`` and ``right``.
    """

    kind: SupportPhase
    start: float
    end: float
    left: Footstep
    right: Footstep
    swing_from: Footstep | None = None
    swing_to: Footstep | None = None

    @property
    def duration(self) -> float:
        return self.end - self.start


def _xy(v) -> tuple[float, float]:
    return (float(v[0]), float(v[1]))


def _phase_at(phases, t: float):
    """The phase of a time-ordered tuple containing t (clamped to the first and the last)."""
    starts = [p.start for p in phases]
    i = int(np.searchsorted(starts, t, side="right")) - 1
    return phases[min(max(i, 0), len(phases) - 1)]


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class BipedGait:
    """A planned biped walk: phases in time order, covering [0, duration] without gaps."""

    phases: tuple[Phase, ...]
    swing_height: float
    start_delay: float = 0.0  # [s] ZMP held between the feet at the start and the end

    @property
    def duration(self) -> float:
        return self.phases[-1].end

    @property
    def footsteps(self) -> tuple[Footstep, ...]:
        """Every touchdown, in order (the initial stance excluded)."""
        return tuple(p.swing_to for p in self.phases if p.swing_to is not None)

    def phase_at(self, t: float) -> Phase:
        """The phase containing t (the last one after the end, the first one before 0)."""
        return _phase_at(self.phases, t)

    def zmp_target(self, t) -> np.ndarray:
        """ZMP target on the ground at time(s) t, (2,) or (K, 2) [m]."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty((ts.size, 2))
        for k, tk in enumerate(ts):
            out[k] = self._zmp_one(float(tk))
        return out[0] if np.ndim(t) == 0 else out

    def _zmp_one(self, t: float) -> np.ndarray:
        i = self.phases.index(self.phase_at(t))
        phase = self.phases[i]
        if phase.kind is not SupportPhase.DOUBLE:
            stance = phase.left if phase.kind is SupportPhase.LEFT else phase.right
            return np.array(stance.position)
        # Double support: from where the ZMP was to where it must be next, linearly.
        before = self._anchor(i - 1, end=True)
        after = self._anchor(i + 1, end=False)
        # The first and last phases hold the ZMP between the feet for start_delay (at the
        # start, before the shift; at the end, after it): a CoG at rest needs a reference at
        # rest before it starts to move.
        start, end = phase.start, phase.end
        if i == 0:
            start += self.start_delay
        if i == len(self.phases) - 1 and i > 0:
            end -= self.start_delay
        if end <= start:
            return after
        s = min(max((t - start) / (end - start), 0.0), 1.0)
        return (1.0 - s) * before + s * after

    def _anchor(self, i: int, *, end: bool) -> np.ndarray:
        """ZMP at the boundary with phase i: its stance foot, or between the feet if none."""
        if 0 <= i < len(self.phases) and self.phases[i].kind is not SupportPhase.DOUBLE:
            p = self.phases[i]
            return np.array((p.left if p.kind is SupportPhase.LEFT else p.right).position)
        edge = self.phases[0] if i < 0 else self.phases[-1]
        return 0.5 * (np.array(edge.left.position) + np.array(edge.right.position))

    def swing_foot(self, t: float) -> tuple[Side, np.ndarray] | None:
        """The swing foot and its position (x, y, height) at t, or None in double support.

        Horizontal motion is a smooth (minimum-jerk) blend from lift-off to touchdown; the
        height is swing_height · sin²(π s), zero velocity at both ends.
        """
        phase = self.phase_at(t)
        if phase.swing_from is None or phase.swing_to is None:
            return None
        s = min(max((t - phase.start) / phase.duration, 0.0), 1.0)
        blend = s**3 * (10 - 15 * s + 6 * s**2)
        a, b = np.array(phase.swing_from.position), np.array(phase.swing_to.position)
        xy = a + blend * (b - a)
        return phase.swing_to.side, np.array(
            [xy[0], xy[1], self.swing_height * math.sin(math.pi * s) ** 2]
        )

    def support_polygon(self, t: float, sole_length: float, sole_width: float) -> np.ndarray:
        """Corners (M, 2) of the planned support at t: the stance sole(s) (hull in double)."""
        from zmpwalk.geometry import convex_hull

        phase = self.phase_at(t)
        feet = {
            SupportPhase.DOUBLE: (phase.left, phase.right),
            SupportPhase.LEFT: (phase.left,),
            SupportPhase.RIGHT: (phase.right,),
        }[phase.kind]
        half = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * [sole_length / 2, sole_width / 2]
        corners = np.vstack([np.array(f.position) + half @ _rot(f.yaw).T for f in feet])
        return convex_hull(corners)


def plan_biped_walk(
    *,
    n_steps: int,
    step_length: float,
    step_width: float,
    lateral_step: float = 0.0,
    turn_deg: float = 0.0,
    single_support: float,
    double_support: float,
    start_delay: float = 0.5,
    swing_height: float = 0.05,
    first_swing: Side = Side.RIGHT,
    start: tuple[float, float] = (0.0, 0.0),
    start_yaw: float = 0.0,
) -> BipedGait:
    """Plan n steps plus a closing step (see the module docstring).

    Args:
        n_steps: Number of steps (≥ 0; 0 plans standing in double support).
        step_length: Forward advance per step in the heading frame [m].
        step_width: Lateral distance between the feet [m] (> 0).
        lateral_step: Sideways advance per step [m] (positive to the left).
        turn_deg: Heading change per step [deg] (positive to the left).
        single_support / double_support: Phase durations [s].
        start_delay: Extra double support before the first weight shift [s].
        swing_height: Peak swing-foot height [m].
        first_swing: The foot that takes the first step.
        start / start_yaw: Midpoint between the feet and heading at the start.
    """
    if n_steps < 0 or step_width <= 0 or single_support <= 0 or double_support < 0:
        raise ScenarioError(
            "gait: need n_steps ≥ 0, step_width > 0, single_support > 0, double_support ≥ 0"
        )
    yaw = start_yaw
    mid = np.array(start, dtype=float)
    lateral = _rot(yaw) @ np.array([0.0, step_width / 2])
    feet = {
        Side.LEFT: Footstep(Side.LEFT, _xy(mid + lateral), yaw),
        Side.RIGHT: Footstep(Side.RIGHT, _xy(mid - lateral), yaw),
    }
    t = 0.0
    phases: list[Phase] = []

    def double(duration: float) -> None:
        nonlocal t
        phases.append(
            Phase(SupportPhase.DOUBLE, t, t + duration, feet[Side.LEFT], feet[Side.RIGHT])
        )
        t += duration

    double(start_delay + double_support)
    swing = first_swing
    total = n_steps + (1 if n_steps else 0)  # the closing step brings the feet together
    for i in range(total):
        closing = i == n_steps
        stance = feet[swing.other]
        if not closing:
            yaw = yaw + math.radians(turn_deg)
        offset = np.array([0.0 if closing else step_length, (lateral_step if not closing else 0.0)])
        side_sign = 1.0 if swing is Side.LEFT else -1.0
        offset[1] += side_sign * step_width
        target = Footstep(swing, _xy(np.array(stance.position) + _rot(yaw) @ offset), yaw)
        kind = SupportPhase.LEFT if swing is Side.RIGHT else SupportPhase.RIGHT
        phases.append(
            Phase(
                kind, t, t + single_support, feet[Side.LEFT], feet[Side.RIGHT], feet[swing], target
            )
        )
        t += single_support
        feet[swing] = target
        double(double_support if i < total - 1 else double_support + start_delay)
        swing = swing.other
    return BipedGait(phases=tuple(phases), swing_height=swing_height, start_delay=start_delay)


# ----------------------------------------------------------------------------- trot (point feet)

QUADRUPED_FEET = ("FL", "FR", "RL", "RR")
# Nominal feet of assets/quadruped.xml under the trunk centre: hips at (±0.25, ±0.1) m plus the
# 0.05 m lateral thigh offset, so the feet stand at (±0.25, ±0.15) m.
QUADRUPED_HALF_LENGTH = 0.25  # [m]
QUADRUPED_HALF_WIDTH = 0.15  # [m]
_DIAGONALS = (("FL", "RR"), ("FR", "RL"))


def _crossing(a: tuple, b: tuple, c: tuple, d: tuple) -> np.ndarray:
    """Intersection of the lines ab and cd (the two diagonals of a trot are never parallel)."""
    a, b, c, d = (np.asarray(v, dtype=float) for v in (a, b, c, d))
    r, s = b - a, d - c
    det = r[0] * (-s[1]) - r[1] * (-s[0])
    k = ((c - a)[0] * (-s[1]) - (c - a)[1] * (-s[0])) / det
    return a + k * r


@dataclass(frozen=True)
class TrotPhase:
    """One support phase of a point-foot trot on [start, end) [s].

    ``feet`` maps every foot name (``QUADRUPED_FEET``) to its ground position [m] during the
    phase, ``stance`` names the feet in support (a diagonal pair, or all four), and the ZMP
    target moves linearly from ``zmp_from`` to ``zmp_to`` over the phase.
    """

    start: float
    end: float
    feet: tuple[tuple[str, tuple[float, float]], ...]
    stance: tuple[str, ...]
    zmp_from: tuple[float, float]
    zmp_to: tuple[float, float]

    def foot(self, name: str) -> np.ndarray:
        return np.array(dict(self.feet)[name])


@dataclass(frozen=True)
class TrotGait:
    """A planned trot with point feet: phases in time order, covering [0, duration]."""

    phases: tuple[TrotPhase, ...]

    @property
    def duration(self) -> float:
        return self.phases[-1].end

    def phase_at(self, t: float) -> TrotPhase:
        """The phase containing t (the last one after the end, the first one before 0)."""
        return _phase_at(self.phases, t)

    def zmp_target(self, t) -> np.ndarray:
        """ZMP target on the ground at time(s) t, (2,) or (K, 2) [m]."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty((ts.size, 2))
        for k, tk in enumerate(ts):
            p = self.phase_at(float(tk))
            s = min(max((tk - p.start) / (p.end - p.start), 0.0), 1.0)
            out[k] = (1.0 - s) * np.array(p.zmp_from) + s * np.array(p.zmp_to)
        return out[0] if np.ndim(t) == 0 else out

    def support_points(self, t: float) -> np.ndarray:
        """Ground positions (M, 2) of the stance feet at t: 2 (a diagonal segment) or 4."""
        p = self.phase_at(t)
        return np.array([p.foot(n) for n in p.stance])


def plan_trot(
    *,
    n_steps: int,
    step_length: float,
    step_duration: float,
    start_delay: float = 0.5,
    half_length: float = QUADRUPED_HALF_LENGTH,
    half_width: float = QUADRUPED_HALF_WIDTH,
) -> TrotGait:
    """A straight trot with point feet along +x (seed §3.4.2, Fig. 11).

    The robot stands square (four-foot support, ZMP at the centre) for ``start_delay``, then
    the diagonal pairs (FL, RR) and (FR, RL) support in turn, ``n_steps`` phases of
    ``step_duration`` with no four-foot phase between them, and it stands square again for
    ``start_delay``. Each swing moves its pair 2 · step_length forward (the first and the last
    swing: step_length, to stagger and to square the feet), so the body advances step_length per
    step. In a diagonal phase the ZMP target runs along the stance diagonal from its crossing
    with the previous diagonal to its crossing with the next one: at each switch it sits on both
    segments, so the ZMP passes from support segment to support segment continuously.

    Args:
        n_steps: Diagonal support phases (≥ 2: the first swing staggers, the last squares).
        step_length: Body advance per step [m].
        step_duration: Duration of one diagonal support phase [s].
        start_delay: Four-foot stance at the start and at the end [s].
        half_length / half_width: Nominal foot placement about the trunk centre [m].
    """
    if n_steps < 2 or step_duration <= 0 or start_delay < 0:
        raise ScenarioError("trot: need n_steps ≥ 2, step_duration > 0, start_delay ≥ 0")
    nominal = {
        "FL": (half_length, half_width),
        "FR": (half_length, -half_width),
        "RL": (-half_length, half_width),
        "RR": (-half_length, -half_width),
    }
    offset = [0.0, 0.0]  # forward offset of pair 0 (FL, RR) and pair 1 (FR, RL)

    def feet() -> tuple:
        return tuple(
            (n, (nominal[n][0] + offset[0 if n in _DIAGONALS[0] else 1], nominal[n][1]))
            for n in QUADRUPED_FEET
        )

    def crossing(fs: tuple) -> np.ndarray:
        f = dict(fs)
        return _crossing(f["RR"], f["FL"], f["RL"], f["FR"])

    phases = []
    t = 0.0
    stand = feet()
    phases.append(TrotPhase(t, t + start_delay, stand, QUADRUPED_FEET, _xy(crossing(stand)),
                            _xy(crossing(stand))))  # fmt: skip
    for i in range(n_steps):
        pair = i % 2  # the stance pair; the other one swings
        before = feet()
        advance = step_length if i in (0, n_steps - 1) else 2.0 * step_length
        offset[1 - pair] += advance
        after = feet()
        t = start_delay + i * step_duration
        phases.append(TrotPhase(t, t + step_duration, before, _DIAGONALS[pair],
                                _xy(crossing(before)), _xy(crossing(after))))  # fmt: skip
    t = start_delay + n_steps * step_duration
    end = feet()
    phases.append(TrotPhase(t, t + start_delay, end, QUADRUPED_FEET, _xy(crossing(end)),
                            _xy(crossing(end))))  # fmt: skip
    return TrotGait(phases=tuple(phases))
