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

import bisect
import enum
import functools
import math
from dataclasses import dataclass

import numpy as np

from zmpwalk.errors import ScenarioError
from zmpwalk.robot_description import QUADRUPED_LEGS

__all__ = [
    "BipedGait", "Footstep", "Phase", "Side", "SupportPhase", "TrotGait", "TrotPhase",
    "phase_span", "plan_biped_walk", "plan_crawl", "plan_trot",
]  # fmt: skip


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


def _phase_index(starts, t: float) -> int:
    """Index of the phase (by its start times, in order) containing t, clamped to the first
    and the last."""
    i = bisect.bisect_right(starts, t) - 1
    return min(max(i, 0), len(starts) - 1)


def phase_span(starts, t: float) -> tuple[int, float, float]:
    """The phase containing t (:func:`_phase_index` of the start times ``starts``, in order) and
    the times [lo, hi) it holds for (±inf beyond the first and the last): a controller looks the
    phase up again only when t leaves them, once a phase instead of every tick."""
    i = _phase_index(starts, t)
    last = len(starts) - 1
    return i, (starts[i] if i > 0 else -math.inf), (starts[i + 1] if i < last else math.inf)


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

    @functools.cached_property
    def _starts(self) -> tuple[float, ...]:
        return tuple(p.start for p in self.phases)

    def phase_index(self, t: float) -> int:
        """Index of the phase containing t (clamped to the first and the last)."""
        return _phase_index(self._starts, t)

    def phase_at(self, t: float) -> Phase:
        """The phase containing t (the last one after the end, the first one before 0)."""
        return self.phases[self.phase_index(t)]

    def zmp_target(self, t) -> np.ndarray:
        """ZMP target on the ground at time(s) t, (2,) or (K, 2) [m]."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty((ts.size, 2))
        for k, tk in enumerate(ts):
            out[k] = self._zmp_one(float(tk))
        return out[0] if np.ndim(t) == 0 else out

    def _zmp_one(self, t: float) -> np.ndarray:
        i = self.phase_index(t)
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

QUADRUPED_FEET = QUADRUPED_LEGS  # the description's leg names: front/rear, left/right
# Nominal feet of assets/quadruped.xml under the trunk centre: hips at (±0.25, ±0.1) m plus the
# 0.05 m lateral thigh offset, so the feet stand at (±0.25, ±0.15) m.
QUADRUPED_HALF_LENGTH = 0.25  # [m]
QUADRUPED_HALF_WIDTH = 0.15  # [m]
_DIAGONALS = (("FL", "RR"), ("FR", "RL"))
# the crawl's swing order, the lateral sequence of walking quadrupeds: each front foot lifts
# after the hind foot of its side, and the three feet left always span a triangle
CRAWL_ORDER = ("RL", "FL", "RR", "FR")


def _crossing(a: tuple, b: tuple, c: tuple, d: tuple) -> np.ndarray:
    """Intersection of the lines ab and cd (the two diagonals of a trot are never parallel)."""
    a, b, c, d = (np.asarray(v, dtype=float) for v in (a, b, c, d))
    r, s = b - a, d - c
    det = r[0] * (-s[1]) - r[1] * (-s[0])
    k = ((c - a)[0] * (-s[1]) - (c - a)[1] * (-s[0])) / det
    return a + k * r


def _incentre(points: np.ndarray) -> np.ndarray:
    """The centre of a triangle's inscribed circle (the point farthest from its edges)."""
    a, b, c = points
    la, lb, lc = np.linalg.norm(b - c), np.linalg.norm(c - a), np.linalg.norm(a - b)
    return (la * a + lb * b + lc * c) / (la + lb + lc)


@dataclass(frozen=True)
class TrotPhase:
    """One support phase of a point-foot quadruped gait on [start, end) [s].

    ``feet`` maps every foot name (``QUADRUPED_FEET``) to its ground position [m] during the
    phase (a swinging foot: where it lifts off; it lands where the next phase has it),
    ``stance`` names the feet in support (a diagonal pair, three feet, or all four), the ZMP
    target moves linearly from ``zmp_from`` to ``zmp_to`` over the phase, and ``heading`` is
    the trunk's planned yaw [rad].
    """

    start: float
    end: float
    feet: tuple[tuple[str, tuple[float, float]], ...]
    stance: tuple[str, ...]
    zmp_from: tuple[float, float]
    zmp_to: tuple[float, float]
    heading: float = 0.0

    @property
    def duration(self) -> float:
        return self.end - self.start

    def foot(self, name: str) -> np.ndarray:
        return np.array(dict(self.feet)[name])

    @property
    def swing(self) -> tuple[str, ...]:
        """The feet in the air."""
        return tuple(n for n in QUADRUPED_FEET if n not in self.stance)


@dataclass(frozen=True)
class TrotGait:
    """A planned point-foot gait (trot or crawl): phases in time order, covering
    [0, duration], and the swing feet's apex height [m]."""

    phases: tuple[TrotPhase, ...]
    swing_height: float = 0.05
    kind: str = "trot"

    @property
    def duration(self) -> float:
        return self.phases[-1].end

    @property
    def start_delay(self) -> float:
        """The four-foot stance at the start (and at the end) [s]."""
        return self.phases[0].duration

    @functools.cached_property
    def _starts(self) -> tuple[float, ...]:
        return tuple(p.start for p in self.phases)

    def phase_index(self, t: float) -> int:
        """Index of the phase containing t (clamped to the first and the last)."""
        return _phase_index(self._starts, t)

    def phase_at(self, t: float) -> TrotPhase:
        """The phase containing t (the last one after the end, the first one before 0)."""
        return self.phases[self.phase_index(t)]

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
        """Ground positions (M, 2) of the stance feet at t: 2 (a diagonal segment), 3 or 4."""
        p = self.phase_at(t)
        return np.array([p.foot(n) for n in p.stance])

    @property
    def footsteps(self) -> tuple[tuple[str, tuple[float, float], float], ...]:
        """Every planned touchdown: (foot, position, time) in time order."""
        out = []
        for before, after in zip(self.phases[:-1], self.phases[1:], strict=True):
            for name in before.swing:
                out.append((name, _xy(after.foot(name)), after.start))
        return tuple(out)


def _body_poses(n: int, step_length: float, lateral_step: float, turn: float, start) -> list:
    """Body poses (x, y, yaw) after 0..n steps: each step advances (step_length, lateral_step)
    in the heading frame of the step, then turns by ``turn`` [rad]."""
    x, y, yaw = start
    poses = [(x, y, yaw)]
    for _ in range(n):
        c, s = math.cos(yaw), math.sin(yaw)
        x += c * step_length - s * lateral_step
        y += s * step_length + c * lateral_step
        yaw += turn
        poses.append((x, y, yaw))
    return poses


def _nominal(half_length: float, half_width: float) -> dict[str, tuple[float, float]]:
    """Every foot's place in the body frame [m]."""
    return {
        "FL": (half_length, half_width),
        "FR": (half_length, -half_width),
        "RL": (-half_length, half_width),
        "RR": (-half_length, -half_width),
    }


def _first_feet(pose, nominal: dict, start_feet: dict | None) -> dict[str, tuple[float, float]]:
    """Where the feet stand at the start: given, or the nominal places about the first pose."""
    if start_feet is not None:
        return {n: _xy(start_feet[n]) for n in QUADRUPED_FEET}
    return {n: _placed(n, pose, nominal) for n in QUADRUPED_FEET}


def _placed(name: str, pose, nominal: dict) -> tuple[float, float]:
    x, y, yaw = pose
    nx, ny = nominal[name]
    c, s = math.cos(yaw), math.sin(yaw)
    return (x + c * nx - s * ny, y + s * nx + c * ny)


def plan_trot(
    *,
    n_steps: int,
    step_length: float,
    step_duration: float,
    start_delay: float = 0.5,
    half_length: float = QUADRUPED_HALF_LENGTH,
    half_width: float = QUADRUPED_HALF_WIDTH,
    four_foot: float = 0.0,
    lateral_step: float = 0.0,
    turn_deg: float = 0.0,
    swing_height: float = 0.05,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    start_feet: dict | None = None,
) -> TrotGait:
    """A trot with point feet (seed §3.4.2, Fig. 11).

    The robot stands square (four-foot support, ZMP at the centre) for ``start_delay``, then
    the diagonal pairs (FL, RR) and (FR, RL) support in turn, ``n_steps`` phases of
    ``step_duration`` (with a four-foot phase of ``four_foot`` between them, 0: none), and it
    stands square again for ``start_delay``. The body advances one step per phase (body poses
    B_0 … B_{n−1}: each step moves (step_length, lateral_step) in the step's heading frame and
    turns by turn_deg); the pair swinging in phase i lands at the nominal feet of B_{i+1}
    (the last swing: of B_{n−1}, which squares the feet), so a straight trot's swings move a
    pair 2 · step_length (the first and the last: step_length). In a diagonal phase the ZMP
    target runs along the stance diagonal from its crossing with the previous diagonal to its
    crossing with the next one: at each switch it sits on both segments, so the ZMP passes from
    support segment to support segment continuously.

    Args:
        n_steps: Diagonal support phases (≥ 2: the first swing staggers, the last squares).
        step_length: Body advance per step [m] (negative: backwards).
        step_duration: Duration of one diagonal support phase [s].
        start_delay: Four-foot stance at the start and at the end [s].
        half_length / half_width: Nominal foot placement about the trunk centre [m].
        four_foot: Four-foot phase between diagonal phases [s].
        lateral_step: Sideways body motion per step [m] (positive to the left).
        turn_deg: Heading change per step [deg] (positive counter-clockwise).
        swing_height: Apex of the swing feet [m].
        start: Body pose (x, y, yaw) at the start [m, m, rad].
        start_feet: Where the feet stand at the start (name → (x, y)); None: the nominal feet
            of ``start``.
    """
    if n_steps < 2 or step_duration <= 0 or start_delay < 0 or four_foot < 0:
        raise ScenarioError(
            "trot: need n_steps ≥ 2, step_duration > 0, start_delay ≥ 0 and four_foot ≥ 0"
        )
    nominal = _nominal(half_length, half_width)
    poses = _body_poses(n_steps - 1, step_length, lateral_step, math.radians(turn_deg), start)
    feet = _first_feet(poses[0], nominal, start_feet)

    def now() -> tuple:
        return tuple((n, feet[n]) for n in QUADRUPED_FEET)

    def crossing(fs: tuple) -> tuple[float, float]:
        f = dict(fs)
        return _xy(_crossing(f["RR"], f["FL"], f["RL"], f["FR"]))

    stand = now()
    centre = crossing(stand)
    phases = [TrotPhase(0.0, start_delay, stand, QUADRUPED_FEET, centre, centre, poses[0][2])]
    t = start_delay
    for i in range(n_steps):
        pair = i % 2  # the stance pair; the other one swings
        before = now()
        landing = poses[min(i + 1, n_steps - 1)]
        for name in _DIAGONALS[1 - pair]:
            feet[name] = _placed(name, landing, nominal)
        after = now()
        heading = poses[i][2]
        phases.append(TrotPhase(t, t + step_duration, before, _DIAGONALS[pair],
                                crossing(before), crossing(after), heading))  # fmt: skip
        t += step_duration
        if four_foot > 0 and i < n_steps - 1:
            c = crossing(after)
            phases.append(TrotPhase(t, t + four_foot, after, QUADRUPED_FEET, c, c, heading))
            t += four_foot
    end = now()
    c = crossing(end)
    phases.append(TrotPhase(t, t + start_delay, end, QUADRUPED_FEET, c, c, poses[-1][2]))
    return TrotGait(phases=tuple(phases), swing_height=swing_height, kind="trot")


def plan_crawl(
    *,
    n_steps: int,
    step_length: float,
    swing_duration: float,
    shift_duration: float,
    start_delay: float = 0.5,
    half_length: float = QUADRUPED_HALF_LENGTH,
    half_width: float = QUADRUPED_HALF_WIDTH,
    lateral_step: float = 0.0,
    turn_deg: float = 0.0,
    swing_height: float = 0.05,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    start_feet: dict | None = None,
) -> TrotGait:
    """A statically stable crawl: one foot at a time (order ``CRAWL_ORDER``), the other three
    supporting.

    Before each swing a four-foot phase of ``shift_duration`` moves the ZMP target to the
    incentre of the triangle the three other feet will span (the point farthest from its
    edges); it rests there while the foot swings for ``swing_duration``. Body poses advance
    one step per swing; the foot of swing j lands at the nominal place of pose B_{j+1}, the
    last four swings at B_{n−3} (so the feet end square), and a foot moves up to
    4 · step_length per swing.

    Args:
        n_steps: Swings (≥ 4: every foot once).
        step_length: Body advance per swing [m].
        swing_duration / shift_duration: Three-foot swing phase and four-foot ZMP shift [s].
        Others as :func:`plan_trot`.
    """
    if n_steps < 4 or swing_duration <= 0 or shift_duration <= 0 or start_delay < 0:
        raise ScenarioError(
            "crawl: need n_steps ≥ 4, swing and shift durations > 0, start_delay ≥ 0"
        )
    nominal = _nominal(half_length, half_width)
    poses = _body_poses(n_steps - 3, step_length, lateral_step, math.radians(turn_deg), start)
    feet = _first_feet(poses[0], nominal, start_feet)

    def now() -> tuple:
        return tuple((n, feet[n]) for n in QUADRUPED_FEET)

    stand = now()
    centre = _xy(np.mean([feet[n] for n in QUADRUPED_FEET], axis=0))
    phases = [TrotPhase(0.0, start_delay, stand, QUADRUPED_FEET, centre, centre, poses[0][2])]
    t = start_delay
    zmp = centre
    for j in range(n_steps):
        name = CRAWL_ORDER[j % 4]
        stance = tuple(n for n in QUADRUPED_FEET if n != name)
        target = _xy(_incentre(np.array([feet[n] for n in stance])))
        heading = poses[min(j, len(poses) - 1)][2]
        before = now()
        phases.append(TrotPhase(t, t + shift_duration, before, QUADRUPED_FEET, zmp, target,
                                heading))  # fmt: skip
        t += shift_duration
        phases.append(TrotPhase(t, t + swing_duration, before, stance, target, target, heading))
        t += swing_duration
        feet[name] = _placed(name, poses[min(j + 1, len(poses) - 1)], nominal)
        zmp = target
    end = now()
    centre = _xy(np.mean([feet[n] for n in QUADRUPED_FEET], axis=0))
    phases.append(TrotPhase(t, t + shift_duration, end, QUADRUPED_FEET, zmp, centre,
                            poses[-1][2]))  # fmt: skip
    t += shift_duration
    phases.append(TrotPhase(t, t + start_delay, end, QUADRUPED_FEET, centre, centre,
                            poses[-1][2]))  # fmt: skip
    return TrotGait(phases=tuple(phases), swing_height=swing_height, kind="crawl")
