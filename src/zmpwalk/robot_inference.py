"""Infer a :class:`~zmpwalk.robot_description.RobotDescription` from a compiled MJCF model,
completed or overridden by a robot file (:mod:`zmpwalk.robot_file`).

What is inferred, in the stance pose (keyframe ``stance``, else ``stand``, else the first
keyframe, else ``qpos0``; after ``mj_forward``):

* the floor: the worldbody's plane geom (exactly one);
* the trunk: the body of the model's only free joint (the floating base);
* the legs: every leaf body of the robot's kinematic tree that carries a geom touching the
  ground (within :data:`TOUCH_TOLERANCE` of the robot's lowest point) is a foot, the chain of
  bodies from the trunk down to it a leg, its joints the leg's joints in order; the touching
  geom's type gives the contact (box: ``sole``, sphere: ``point``);
* the legs' names from their hips' positions in the trunk's frame: left is +y, front is +x;
* each leg's hip pitch joint (the chain's first hinge whose axis is along the trunk's y) and
  knee (the next one, on a body further down);
* posture joints: the joints of the robot outside every leg (arms, head, waist);
* torque limits from each motor's ``ctrlrange`` times its gear.

Whatever cannot be inferred unambiguously raises :class:`~zmpwalk.errors.ModelError` saying
why and which robot-file key would settle it.
"""

from __future__ import annotations

import math
from types import MappingProxyType

import mujoco
import numpy as np

from zmpwalk.errors import ModelError
from zmpwalk.robot_description import (
    BIPED_GROUPS,
    BIPED_LEGS,
    QUADRUPED_GROUPS,
    QUADRUPED_LEGS,
    Contact,
    FootKind,
    Leg,
    RobotDescription,
)
from zmpwalk.robot_file import LegSpec, RobotFile

__all__ = ["TOUCH_TOLERANCE", "describe", "stance_key"]

TOUCH_TOLERANCE = 0.01  # [m] a geom this close to the robot's lowest point touches the ground
PITCH_ALIGNMENT = math.cos(math.radians(15.0))  # |axis · trunk y| of a pitch joint, at least
STANCE_KEYS = ("stance", "stand")  # tried in order, then the first keyframe

_BODY, _JOINT, _GEOM, _KEY = (
    mujoco.mjtObj.mjOBJ_BODY,
    mujoco.mjtObj.mjOBJ_JOINT,
    mujoco.mjtObj.mjOBJ_GEOM,
    mujoco.mjtObj.mjOBJ_KEY,
)


def _name(model: mujoco.MjModel, kind, i: int) -> str:
    return mujoco.mj_id2name(model, kind, i) or ""


def stance_key(model: mujoco.MjModel, requested: str | None = None) -> str:
    """The stance keyframe's name: ``requested``, else ``stance``, ``stand``, the first
    keyframe; "" when the model has none (or its first one is unnamed)."""
    if requested is not None:
        return requested
    for key in STANCE_KEYS:
        if mujoco.mj_name2id(model, _KEY, key) >= 0:
            return key
    return _name(model, _KEY, 0) if model.nkey else ""


def _lowest_point(model: mujoco.MjModel, data: mujoco.MjData, g: int, normal, origin) -> float:
    """Signed height [m] of geom ``g``'s lowest point above the plane (normal, origin)."""
    centre = float(normal @ (data.geom_xpos[g] - origin))
    rot = data.geom_xmat[g].reshape(3, 3)
    size = model.geom_size[g]
    local = normal @ rot  # the plane's normal in the geom's frame
    t = model.geom_type[g]
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return centre - size[0]
    if t in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
        radial = math.sqrt(max(0.0, 1.0 - local[2] ** 2))
        if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            return centre - abs(local[2]) * size[1] - size[0]
        return centre - abs(local[2]) * size[1] - radial * size[0]
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return centre - float(np.linalg.norm(local * size))
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return centre - float(np.abs(local) @ size)
    # meshes and the rest: their local bounding box
    aabb = model.geom_aabb[g]
    return centre + float(local @ aabb[:3]) - float(np.abs(local) @ aabb[3:])


def describe(
    model: mujoco.MjModel, where: str, robot_file: RobotFile | None = None
) -> tuple[RobotDescription, list[str]]:
    """The model's robot description, and notes on what was inferred (for ``robot init``).

    Args:
        model: The compiled model (robot and world).
        where: The MJCF file (for messages and the description's ``model``).
        robot_file: Overrides; None: infer everything.

    Raises:
        ModelError: The model cannot be described (the message says why).
        RobotFileError: The robot file names something the model does not have.
    """
    notes: list[str] = []
    rf = robot_file

    def fail_file(key: str, message: str) -> ModelError:
        return rf.fail(key, message) if rf is not None else ModelError(f"{where}: {message}")

    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    if len(free) != 1:
        raise ModelError(
            f"{where}: expected exactly one free joint (the floating base), found {len(free)}"
        )
    base = int(model.jnt_bodyid[free[0]])
    children: dict[int, list[int]] = {}
    for b in range(1, model.nbody):
        children.setdefault(int(model.body_parentid[b]), []).append(b)

    def subtree(root: int) -> list[int]:
        out, stack = [], [root]
        while stack:
            b = stack.pop()
            out.append(b)
            stack.extend(reversed(children.get(b, [])))
        return sorted(out)

    robot_bodies = subtree(base)

    # the floor
    planes = [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == 0 and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
    ]
    if rf is not None and rf.floor is not None:
        floor = mujoco.mj_name2id(model, _GEOM, rf.floor)
        if floor not in planes:
            shown = ", ".join(_name(model, _GEOM, g) or "(unnamed)" for g in planes)
            raise fail_file(
                "floor", f"{rf.floor!r} is not a plane geom in the worldbody (planes: {shown})"
            )
    elif len(planes) == 1:
        floor = planes[0]
        notes.append(f"floor: the worldbody's plane geom {_name(model, _GEOM, floor)!r}")
    elif not planes:
        raise ModelError(
            f"{where}: no plane geom in the worldbody: the model must contain the ground as a "
            "plane (the MJCF is the whole world)"
        )
    else:
        shown = ", ".join(_name(model, _GEOM, g) or "(unnamed)" for g in planes)
        raise ModelError(
            f"{where}: several plane geoms in the worldbody ({shown}): name the ground in a "
            "robot file (floor = ...)"
        )
    floor_name = _name(model, _GEOM, floor)
    if not floor_name:
        raise ModelError(f"{where}: the floor plane has no name: give it one (name=...)")

    # the stance pose
    key_name = stance_key(model, rf.stance_key if rf is not None else None)
    data = mujoco.MjData(model)
    if key_name:
        k = mujoco.mj_name2id(model, _KEY, key_name)
        if k < 0:
            raise fail_file("stance_key", f"the model has no keyframe {key_name!r}")
        data.qpos[:] = model.key_qpos[k]
        if rf is None or rf.stance_key is None:
            notes.append(f"stance: keyframe {key_name!r}")
    elif model.nkey:
        raise ModelError(f"{where}: the first keyframe has no name: name it (stance or stand)")
    else:
        notes.append("stance: no keyframe, qpos0 (add a keyframe named stance)")
    mujoco.mj_forward(model, data)

    # the trunk
    if rf is not None and rf.trunk is not None:
        trunk = mujoco.mj_name2id(model, _BODY, rf.trunk)
        if trunk < 0 or trunk not in robot_bodies:
            raise fail_file(
                "trunk.body",
                f"{rf.trunk!r} is not a body of the floating robot "
                f"(the free joint's body {_name(model, _BODY, base)!r} or below it)",
            )
    else:
        trunk = base
        notes.append(f"trunk: {_name(model, _BODY, base)!r}, the free joint's body")
    if not _name(model, _BODY, trunk) or not _name(model, _BODY, base):
        raise ModelError(f"{where}: the floating base (the free joint's body) has no name")
    trunk_rot = data.xmat[trunk].reshape(3, 3)

    def collides(g: int) -> bool:
        return bool(
            (model.geom_contype[g] & model.geom_conaffinity[floor])
            or (model.geom_contype[floor] & model.geom_conaffinity[g])
        )

    def ancestors(body: int) -> list[int]:
        out = []
        while body > 0:
            body = int(model.body_parentid[body])
            out.append(body)
        return out

    def chain(foot: int, feet: list[int]) -> list[int]:
        """The bodies of ``foot``'s leg, hip to foot: up from the foot to the trunk, or to a
        body above other ``feet`` too (a waist or pelvis that the legs hang from), exclusive."""
        shared = {b for f in feet if f != foot for b in ancestors(f)}
        out = [foot]
        b = int(model.body_parentid[foot])
        while b not in (trunk, base, 0) and b not in shared:
            out.append(b)
            b = int(model.body_parentid[b])
        return out[::-1]

    def chain_joints(bodies: list[int]) -> list[int]:
        return [
            j
            for b in bodies
            for j in range(model.njnt)
            if model.jnt_bodyid[j] == b and j != free[0]
        ]

    normal = data.geom_xmat[floor].reshape(3, 3)[:, 2].copy()
    origin = data.geom_xpos[floor].copy()
    robot_geoms = [
        g for g in range(model.ngeom) if model.geom_bodyid[g] in robot_bodies and collides(g)
    ]
    if not robot_geoms:
        raise ModelError(f"{where}: no robot geom collides with the floor (contype/conaffinity)")
    height = {g: _lowest_point(model, data, g, normal, origin) for g in robot_geoms}
    lowest = min(height.values())

    def contact_of(foot: int, kind: FootKind | None, geom_name: str | None, key: str) -> Contact:
        want = {
            FootKind.SOLE: mujoco.mjtGeom.mjGEOM_BOX,
            FootKind.POINT: mujoco.mjtGeom.mjGEOM_SPHERE,
        }
        foot_name = _name(model, _BODY, foot)
        if geom_name is not None:
            g = mujoco.mj_name2id(model, _GEOM, geom_name)
            if g < 0 or model.geom_bodyid[g] != foot:
                raise fail_file(
                    f"{key}.geom", f"{geom_name!r} is not a geom of the foot body {foot_name!r}"
                )
            candidates = [g]
        else:
            own = [g for g in robot_geoms if model.geom_bodyid[g] == foot]
            candidates = sorted(own, key=lambda g: (round(height[g] - lowest, 6), g))
            if kind is not None:
                candidates = [g for g in candidates if model.geom_type[g] == want[kind]]
            if not candidates:
                shape = "a box geom (sole)" if kind is FootKind.SOLE else "a sphere geom"
                raise fail_file(
                    f"{key}.contact",
                    f"foot {foot_name!r} has no {shape} that collides with the floor",
                )
        g = candidates[0]
        types = {
            mujoco.mjtGeom.mjGEOM_BOX: FootKind.SOLE,
            mujoco.mjtGeom.mjGEOM_SPHERE: FootKind.POINT,
        }
        found = types.get(int(model.geom_type[g]))
        gname = _name(model, _GEOM, g)
        if found is None or (kind is not None and found is not kind):
            shape = mujoco.mjtGeom(int(model.geom_type[g])).name.removeprefix("mjGEOM_").lower()
            raise fail_file(
                f"{key}.contact" if rf is not None and rf.legs is not None else "legs",
                f"foot {foot_name!r} touches the ground with a {shape} geom "
                f"{gname or '(unnamed)'!r}: zmpwalk needs a box (sole) or a sphere (point) "
                "geom (name one in a robot file's [[legs]] geom)",
            )
        if not collides(g):
            raise fail_file(f"{key}.geom", f"geom {gname!r} does not collide with the floor")
        size = model.geom_size[g]
        dims = tuple(float(s) for s in (size if found is FootKind.SOLE else size[:1]))
        index = int(g - model.body_geomadr[foot])
        return Contact(kind=found, geom=gname, size=dims, index=index)

    def hip_position(bodies: list[int]) -> np.ndarray:
        return trunk_rot.T @ (data.xpos[bodies[0]] - data.xpos[trunk])

    def pitch_roles(name: str, joints: list[int], spec: LegSpec | None, key: str):
        def axis_y(j: int) -> float:
            return abs(float(trunk_rot[:, 1] @ data.xaxis[j]))

        def by_name(role: str, joint: str) -> int:
            j = mujoco.mj_name2id(model, _JOINT, joint)
            if j not in joints:
                raise fail_file(f"{key}.{role}", f"{joint!r} is not one of leg {name!r}'s joints")
            return j

        hinges = [j for j in joints if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
        pitch = [j for j in hinges if axis_y(j) >= PITCH_ALIGNMENT]
        if spec is not None and spec.hip_pitch is not None:
            hip = by_name("hip_pitch", spec.hip_pitch)
        elif pitch:
            hip = pitch[0]
        else:
            raise fail_file(
                key,
                f"leg {name!r} has no hinge about the trunk's y axis (a hip "
                "pitch joint): name it in a robot file (hip_pitch = ...)",
            )
        if spec is not None and spec.knee is not None:
            knee = by_name("knee", spec.knee)
        else:
            below = [
                j
                for j in pitch
                if joints.index(j) > joints.index(hip)
                and model.jnt_bodyid[j] != model.jnt_bodyid[hip]
            ]
            if not below:
                raise fail_file(
                    key,
                    f"leg {name!r} has no pitch joint below its hip pitch "
                    "joint on another body (a knee): name it in a robot file "
                    "(knee = ...)",
                )
            knee = below[0]
        if (
            joints.index(knee) <= joints.index(hip)
            or model.jnt_bodyid[knee] == model.jnt_bodyid[hip]
        ):
            raise fail_file(
                f"{key}.knee",
                f"leg {name!r}: the knee must come after the hip "
                "pitch joint, on a body further down",
            )
        return hip, knee

    def named(kind, ids: list[int], what: str, leg: str) -> tuple[str, ...]:
        names = tuple(_name(model, kind, i) for i in ids)
        if not all(names):
            raise ModelError(
                f"{where}: leg {leg!r} has an unnamed {what}: name every body and joint of the legs"
            )
        return names

    legs: list[Leg] = []
    if rf is not None and rf.legs is not None:
        file_feet = []
        for i, spec in enumerate(rf.legs):
            foot = mujoco.mj_name2id(model, _BODY, spec.foot)
            if foot < 0 or foot not in robot_bodies or foot in (trunk, base):
                raise fail_file(
                    f"legs.{i}.foot", f"{spec.foot!r} is not a body of the robot's legs"
                )
            file_feet.append(foot)
        for i, (spec, foot) in enumerate(zip(rf.legs, file_feet, strict=True)):
            key = f"legs.{i}"
            bodies = chain(foot, file_feet)
            own = chain_joints(bodies)
            joints = []
            for k, jn in enumerate(spec.joints):
                j = mujoco.mj_name2id(model, _JOINT, jn)
                if j < 0:
                    raise fail_file(f"{key}.joints.{k}", f"the model has no joint {jn!r}")
                if j not in own:
                    raise fail_file(
                        f"{key}.joints.{k}",
                        f"joint {jn!r} is not on the chain from the trunk to {spec.foot!r}",
                    )
                joints.append(j)
            if joints != own:
                shown = ", ".join(_name(model, _JOINT, j) for j in own)
                raise fail_file(
                    f"{key}.joints",
                    f"expected every joint from the trunk to {spec.foot!r}, hip to foot: {shown}",
                )
            contact = contact_of(foot, spec.contact, spec.geom, key)
            hip, knee = pitch_roles(spec.name, joints, spec, key)
            legs.append(
                Leg(
                    spec.name,
                    spec.joints,
                    spec.foot,
                    contact,
                    _name(model, _JOINT, hip),
                    _name(model, _JOINT, knee),
                    named(_BODY, bodies, "body", spec.name),
                )
            )
        order = BIPED_LEGS if len(legs) == 2 else QUADRUPED_LEGS
        if sorted(leg.name for leg in legs) != sorted(order):
            raise fail_file(
                "legs",
                f"{len(legs)} legs named {', '.join(leg.name for leg in legs)}"
                f": a biped has legs {', '.join(BIPED_LEGS)}, a quadruped "
                f"{', '.join(QUADRUPED_LEGS)}",
            )
        legs.sort(key=lambda leg: order.index(leg.name))
    else:
        leaves = [b for b in robot_bodies if b not in children and b not in (trunk, base)]
        feet = [
            b
            for b in leaves
            if any(
                model.geom_bodyid[g] == b and height[g] <= lowest + TOUCH_TOLERANCE
                for g in robot_geoms
            )
        ]
        chains = [chain(f, feet) for f in feet]
        hips = [hip_position(c) for c in chains]
        shown = ", ".join(_name(model, _BODY, f) or "(unnamed)" for f in feet) or "none"
        if len(feet) == 2:
            order = sorted(range(2), key=lambda i: -hips[i][1])
            if hips[order[0]][1] - hips[order[1]][1] < 1e-3:
                raise ModelError(
                    f"{where}: the two legs' hips are not left and right of the "
                    "trunk (y): name the legs in a robot file ([[legs]])"
                )
            names = BIPED_LEGS
        elif len(feet) == 4:
            by_x = sorted(range(4), key=lambda i: -hips[i][0])
            front, rear = by_x[:2], by_x[2:]
            if min(hips[i][0] for i in front) - max(hips[i][0] for i in rear) < 1e-3:
                raise ModelError(
                    f"{where}: cannot tell the front legs from the rear ones (hip "
                    "x): name the legs in a robot file ([[legs]])"
                )
            order = [
                *sorted(front, key=lambda i: -hips[i][1]),
                *sorted(rear, key=lambda i: -hips[i][1]),
            ]
            names = QUADRUPED_LEGS
        else:
            raise ModelError(
                f"{where}: found {len(feet)} feet (leaf bodies touching the ground in the "
                f"stance: {shown}): zmpwalk controls bipeds (2 legs) and quadrupeds (4); "
                "check the stance keyframe or describe the legs in a robot file ([[legs]])"
            )
        for name, i in zip(names, order, strict=True):
            bodies = chains[i]
            foot = bodies[-1]
            joints = chain_joints(bodies)
            foot_name = _name(model, _BODY, foot)
            contact = contact_of(foot, None, None, f"legs.{name}")
            hip, knee = pitch_roles(name, joints, None, "legs")
            legs.append(
                Leg(
                    name,
                    named(_JOINT, joints, "joint", name),
                    foot_name,
                    contact,
                    _name(model, _JOINT, hip),
                    _name(model, _JOINT, knee),
                    named(_BODY, bodies, "body", name),
                )
            )
        notes.append(
            f"legs: {len(legs)} leaf chains touch the ground in the stance: "
            + ", ".join(f"{leg.name} → {leg.foot}" for leg in legs)
        )
    kinds = {leg.contact.kind for leg in legs}
    if len(legs) == 2 and kinds != {FootKind.SOLE}:
        raise ModelError(
            f"{where}: a biped needs box soles on both feet (found "
            f"{', '.join(leg.contact.kind.value for leg in legs)} contacts)"
        )
    if len(legs) == 4 and kinds != {FootKind.POINT}:
        raise ModelError(f"{where}: a quadruped needs sphere (point) feet on all four legs")
    in_legs = {j for leg in legs for j in leg.joints}
    posture = tuple(
        _name(model, _JOINT, j) or f"#{j}"
        for j in range(model.njnt)
        if j != free[0]
        and model.jnt_bodyid[j] in robot_bodies
        and _name(model, _JOINT, j) not in in_legs
    )
    if posture:
        notes.append(f"posture joints (outside the legs): {', '.join(posture)}")
    limits = {}
    for a in range(model.nu):
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        j = int(model.actuator_trnid[a, 0])
        gear = float(model.actuator_gear[a, 0])
        low, high = (float(v) * gear for v in model.actuator_ctrlrange[a])
        limits[_name(model, _JOINT, j) or f"#{j}"] = (low, high)
    notes.append("torque limits: the motors' ctrlrange × gear")
    groups = BIPED_GROUPS if len(legs) == 2 else QUADRUPED_GROUPS
    description = RobotDescription(
        trunk=_name(model, _BODY, trunk),
        base=_name(model, _BODY, base),
        legs=tuple(legs),
        posture_joints=posture,
        torque_limits=MappingProxyType(limits),
        stance_key=key_name,
        floor=floor_name,
        groups=groups,
        model=where,
    )
    return description, notes
