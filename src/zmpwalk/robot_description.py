"""The robot description: the only place a legged robot's specifics live.

A :class:`RobotDescription` says which MJCF body is the trunk, which joint chains are legs and
which body ends each leg (its foot, with a box sole or a sphere point contact), the torque
limits, the stance keyframe, the floor geom, and the leg groups the gaits use. Planning and
control look robot parts up through it, never by a typed MJCF name, so a model with every name
changed is controlled the same way. It is built from the MJCF by
:func:`zmpwalk.robot_inference.describe` (inferred, completed or overridden by a robot file,
:mod:`zmpwalk.robot_file`).

Legs carry role names, not MJCF names: a biped's legs are ``left`` and ``right``, a
quadruped's ``FL``, ``FR``, ``RL``, ``RR`` (front/rear, left/right), in that order; the feet
of :class:`~zmpwalk.robot.RobotIndex` follow the same order. This module is plain data (no
MuJoCo), so the gait layer can use the leg names too.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

__all__ = [
    "BIPED_LEGS",
    "QUADRUPED_LEGS",
    "TRUNK",
    "Contact",
    "FootKind",
    "Leg",
    "RobotDescription",
]

TRUNK = "trunk"  # what a scenario's disturbance ``body`` says for the description's trunk
BIPED_LEGS = ("left", "right")
QUADRUPED_LEGS = ("FL", "FR", "RL", "RR")
# the groups of legs that move together in the gaits, by family
BIPED_GROUPS = MappingProxyType({"left": ("left",), "right": ("right",)})
QUADRUPED_GROUPS = MappingProxyType(
    {
        "diagonal_FL_RR": ("FL", "RR"),  # a trot's two diagonals
        "diagonal_FR_RL": ("FR", "RL"),
        "front": ("FL", "FR"),
        "rear": ("RL", "RR"),
        "left": ("FL", "RL"),
        "right": ("FR", "RR"),
    }
)


class FootKind(enum.Enum):
    """Contact geometry of the feet."""

    SOLE = "sole"  # flat box sole: an area of support
    POINT = "point"  # sphere foot: a point of support


@dataclass(frozen=True)
class Contact:
    """A foot's contact with the ground.

    Attributes:
        kind: A box sole or a sphere point.
        geom: Name of the box (sole) or sphere geom on the foot body ("": unnamed).
        size: [m] the box's half sizes (x, y, z), or the sphere's radius as a 1-tuple.
        index: The geom's position among the foot body's geoms (what finds an unnamed one).
    """

    kind: FootKind
    geom: str
    size: tuple[float, ...]
    index: int = 0


@dataclass(frozen=True)
class Leg:
    """One leg: a joint chain from the trunk to a foot.

    Attributes:
        name: Role name (``left``/``right``; ``FL``/``FR``/``RL``/``RR``).
        joints: The chain's joints from the hip to the foot, in order.
        foot: The foot body (the chain's leaf).
        contact: The foot's ground contact.
        hip_pitch: The joint the RHC's 2-link leg pivots at the hip (axis along the trunk's y,
            nearest the trunk).
        knee: The next pitch joint down the chain (the 2-link leg's second joint).
        bodies: The chain's bodies from the hip to the foot, in order.
    """

    name: str
    joints: tuple[str, ...]
    foot: str
    contact: Contact
    hip_pitch: str
    knee: str
    bodies: tuple[str, ...] = ()


@dataclass(frozen=True)
class RobotDescription:
    """A legged robot as planning and control see it.

    Attributes:
        trunk: The trunk body (the body of the free joint unless a robot file says otherwise).
        base: The floating base: the body of the model's only free joint.
        legs: The legs in role order (see the module docstring).
        posture_joints: Joints outside the legs (arms, head, waist), held in posture.
        torque_limits: Per actuated joint, (low, high) [N·m]: ctrlrange times gear.
        stance_key: The standing keyframe's name ("" when the model has none: qpos0).
        floor: The ground plane geom in the worldbody.
        groups: Legs that gaits move together (a biped's sides; a quadruped's diagonals,
            front/rear, sides).
        model: The MJCF file it describes ("" when not from a file).
    """

    trunk: str
    base: str
    legs: tuple[Leg, ...]
    posture_joints: tuple[str, ...]
    torque_limits: Mapping[str, tuple[float, float]]
    stance_key: str
    floor: str
    groups: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: MappingProxyType({}))
    model: str = ""

    @property
    def family(self) -> str | None:
        """``"biped"`` (two legs with box soles), ``"quadruped"`` (four with point feet), or
        None for any other robot."""
        kinds = {leg.contact.kind for leg in self.legs}
        names = tuple(leg.name for leg in self.legs)
        if names == BIPED_LEGS and kinds == {FootKind.SOLE}:
            return "biped"
        if names == QUADRUPED_LEGS and kinds == {FootKind.POINT}:
            return "quadruped"
        return None

    @property
    def foot_kind(self) -> FootKind:
        return self.legs[0].contact.kind

    @property
    def feet(self) -> tuple[str, ...]:
        """The foot bodies, in leg order."""
        return tuple(leg.foot for leg in self.legs)

    @property
    def joints(self) -> tuple[str, ...]:
        """Every joint the description names: the legs' in order, then the posture joints."""
        return tuple(j for leg in self.legs for j in leg.joints) + self.posture_joints

    def leg(self, name: str) -> Leg:
        """The leg with role ``name``.

        Raises:
            KeyError: No such leg.
        """
        for leg in self.legs:
            if leg.name == name:
                return leg
        raise KeyError(f"no leg {name!r}: the legs are {', '.join(self.leg_names)}")

    def leg_index(self, name: str) -> int:
        """Position of leg ``name`` in :attr:`legs` (and of its foot in the robot's index)."""
        return self.leg_names.index(self.leg(name).name)

    @property
    def leg_names(self) -> tuple[str, ...]:
        return tuple(leg.name for leg in self.legs)

    def to_json(self) -> dict[str, Any]:
        """The description as ``robot.json`` stores it (docs/robots.md, "robot.json")."""

        def contact(c: Contact) -> dict[str, Any]:
            out: dict[str, Any] = {
                "contact": c.kind.value,
                "geom": c.geom or None,
                "geom_index": c.index,
            }
            if c.kind is FootKind.SOLE:
                out["half_size"] = list(c.size)
            else:
                out["radius"] = c.size[0]
            return out

        return {
            "model": self.model,
            "family": self.family,
            "trunk": self.trunk,
            "base": self.base,
            "floor": self.floor,
            "stance_key": self.stance_key,
            "feet": [
                {"leg": leg.name, "body": leg.foot, **contact(leg.contact)} for leg in self.legs
            ],
            "legs": [
                {
                    "name": leg.name,
                    "joints": list(leg.joints),
                    "bodies": list(leg.bodies),
                    "foot": leg.foot,
                    "hip_pitch": leg.hip_pitch,
                    "knee": leg.knee,
                }
                for leg in self.legs
            ],
            "joints": list(self.joints),
            "posture_joints": list(self.posture_joints),
            "torque_limits": {j: list(lim) for j, lim in self.torque_limits.items()},
            "groups": {g: list(legs) for g, legs in self.groups.items()},
        }
