"""Robots: MJCF loading, validation, variants (MjSpec) and a frozen id index.

A robot is an MJCF file that describes the whole world (the robot and a ground plane in the
worldbody), optionally with a robot file (:mod:`zmpwalk.robot_file`) that completes its
description. :func:`load_robot` reads it with MuJoCo's model-editing API (``mujoco.MjSpec``),
checks it is something zmpwalk can control (README), describes it
(:func:`zmpwalk.robot_inference.describe`: trunk, legs, feet, floor, stance), applies the
scenario's robot variation and terrain to the spec, compiles it and resolves the description's
names once into a :class:`RobotIndex`. Anything malformed or incompatible raises
:class:`~zmpwalk.errors.ModelError` naming the file and what is wrong.

Two families are recognised from the description: a biped has two legs with box soles (the
support polygon is an area), a quadruped four legs with sphere (point) feet.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import mujoco
import numba
import numpy as np
from numpy.typing import NDArray

from zmpwalk import (
    jit_cache,  # noqa: F401 (numba's disk cache, locked for concurrent processes)
    resources,
)
from zmpwalk.errors import ModelError
from zmpwalk.robot_description import FootKind, Leg, RobotDescription

__all__ = [
    "FootKind",
    "FootPoints",
    "FootPose",
    "Robot",
    "RobotIndex",
    "build_model",
    "contact_geom",
    "is_robot_file",
    "load_description",
    "load_robot",
    "load_spec",
    "write_foot_positions",
]

STEP = "terrain_step"


@dataclass(frozen=True)
class FootPose:
    """Pose of a foot's contact frame in the world.

    Attributes:
        position: (3,) [m] centre of the sole's bottom face (box) or the sphere's lowest point.
        rotation: (3, 3) foot-to-world rotation (columns: the sole's x, y, z axes).
    """

    position: NDArray[np.float64]
    rotation: NDArray[np.float64]


@dataclass(frozen=True)
class RobotIndex:
    """Every id zmpwalk needs, resolved once from names on one compiled model.

    Attributes:
        family: ``"biped"`` or ``"quadruped"`` (from the description's legs).
        base_body: Id of the floating-base body (the one with the free joint).
        base_qpos: Address of the free joint in qpos (7 entries: position, quaternion).
        base_dof: Address of the free joint in qvel (6 entries).
        trunk_body: Id of the description's trunk.
        foot_names: Foot body names, in the description's leg order.
        foot_bodies: (nfeet,) foot body ids.
        foot_geoms: Per foot, the ids of the collidable geoms of the foot's subtree.
        contact_geoms: (nfeet,) the sole box (biped) or foot sphere (quadruped) geom id.
        foot_kind: Sole or point feet.
        robot_bodies: Ids of the robot's bodies (the base's subtree).
        foot_of_body: (nbody,) foot index of each body (subtree of a foot body), −1 otherwise.
        ground_geoms: Ids of the world's collidable geoms (floor, terrain).
        floor_geom: Id of the floor plane.
        actuator_names: (nu,) names.
        actuator_joint: (nu,) id of the joint each motor drives.
        actuator_qpos: (nu,) qpos address of that joint.
        actuator_dof: (nu,) qvel address of that joint.
        actuator_gear: (nu,) joint torque per unit ctrl [N·m].
        ctrl_low, ctrl_high: (nu,) ctrlrange.
    """

    family: str
    base_body: int
    base_qpos: int
    base_dof: int
    trunk_body: int
    foot_names: tuple[str, ...]
    foot_bodies: tuple[int, ...]
    foot_geoms: tuple[tuple[int, ...], ...]
    contact_geoms: tuple[int, ...]
    foot_kind: FootKind
    robot_bodies: tuple[int, ...]
    foot_of_body: NDArray[np.int_]
    ground_geoms: tuple[int, ...]
    floor_geom: int
    actuator_names: tuple[str, ...]
    actuator_joint: NDArray[np.int_]
    actuator_qpos: NDArray[np.int_]
    actuator_dof: NDArray[np.int_]
    actuator_gear: NDArray[np.float64]
    ctrl_low: NDArray[np.float64]
    ctrl_high: NDArray[np.float64]

    @property
    def nfeet(self) -> int:
        return len(self.foot_bodies)


def _robot_path(robot: str | os.PathLike) -> Path:
    text = str(robot)
    if text.endswith((".xml", ".toml")) or os.sep in text or "/" in text:
        return Path(text).expanduser()
    return resources.bundled_robot(text)


def is_robot_file(robot: str | os.PathLike) -> bool:
    """Whether ``robot`` names a robot file (TOML) rather than a bundled robot or an MJCF."""
    return str(robot).endswith(".toml")


def load_spec(robot: str | os.PathLike) -> tuple[mujoco.MjSpec, Path]:
    """Parse a robot's MJCF into an MjSpec (bundled name such as ``"biped"`` or a path).

    The file is untrusted: before MuJoCo's parser sees it, it (and every ``<include>``d file)
    must be a readable regular text file of at most 8 MiB, well-formed XML with a ``<mujoco>``
    root and no DTD or entities, without NaN or infinite numbers, whose ``<replicate>`` counts
    expand to at most 100 000 elements, with a ``<size memory>`` of at most 1 GiB, and whose
    asset files (meshes, textures, height fields) are regular files of at most 256 MiB. These
    are the inputs that would otherwise hang, exhaust memory or read a device.

    Raises:
        ModelError: The file is missing, unreadable, not valid MJCF, or beyond those limits.
    """
    import xml.etree.ElementTree as ET

    max_text = 8 << 20  # [bytes] an MJCF is text: the bundled biped is 6 KiB
    max_asset = 256 << 20  # [bytes] meshes and textures
    max_elements = 100_000  # after <replicate> expansion (the bundled biped has ~100)
    max_memory = 1 << 30  # [bytes] <size memory>: MuJoCo allocates it for every MjData
    max_depth = 8  # nested <include>s
    units = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40, "P": 1 << 50}

    def read_text(file: Path, what: str) -> str:
        if file.is_dir():
            raise ModelError(f"{what} {str(file)!r} is a directory, not an MJCF file")
        if not file.exists():
            raise ModelError(f"{what} {str(file)!r} does not exist")
        if not file.is_file():
            raise ModelError(f"{what} {str(file)!r} is not a regular file (a device or pipe?)")
        try:
            size = file.stat().st_size
            if size > max_text:
                raise ModelError(
                    f"{what} {str(file)!r} has {size} bytes: an MJCF file has at most {max_text}"
                )
            with file.open("rb") as fh:
                data = fh.read(max_text + 1)
        except OSError as exc:
            raise ModelError(
                f"{what} {str(file)!r} cannot be read: {exc.strerror or exc}"
            ) from None
        if b"\0" in data:
            raise ModelError(f"{file}: a binary file, not an MJCF (XML text) file")
        try:
            return data.decode("utf-8")
        except UnicodeDecodeError:
            raise ModelError(f"{file}: not UTF-8 text: an MJCF file is XML text") from None

    def non_finite(value: str) -> bool:
        return any(
            token.lower().lstrip("+-") in ("nan", "inf", "infinity") for token in value.split()
        )

    def memory_bytes(value: str) -> float:
        text = value.strip().upper()
        unit = text[-1:] if text[-1:] in units and text[-1:] else ""
        number = text[: len(text) - len(unit)] if unit else text
        try:
            return float(number) * units[unit]
        except ValueError:
            return math.nan

    def scan(file: Path, what: str, depth: int, asset_dirs: list[Path]) -> int:
        """Checks one file (and its includes); returns its element count after expansion."""
        text = read_text(file, what)
        if "<!DOCTYPE" in text or "<!ENTITY" in text:
            raise ModelError(f"{file}: DTDs and entities are not allowed in an MJCF file")
        try:
            root = ET.fromstring(text)
        except ET.ParseError as exc:
            raise ModelError(f"{file}: cannot parse the MJCF: not well-formed XML: {exc}") from None
        if root.tag != "mujoco":
            raise ModelError(f"{file}: the root element is <{root.tag}>: expected <mujoco>")
        for compiler in root.iter("compiler"):
            for key in ("assetdir", "meshdir", "texturedir"):
                if compiler.get(key):
                    asset_dirs.append(file.parent / compiler.get(key, ""))

        def walk(element: ET.Element, multiplicity: int) -> int:
            count = multiplicity
            tag = element.tag if isinstance(element.tag, str) else "?"
            for key, value in element.attrib.items():
                if non_finite(value):
                    raise ModelError(
                        f"{file}: <{tag} {key}={value!r}>: NaN and infinite numbers are not allowed"
                    )
            if tag == "replicate":
                try:
                    n = int(element.get("count", "1"))
                except ValueError:
                    raise ModelError(
                        f"{file}: <replicate count={element.get('count')!r}>: expected an integer"
                    ) from None
                multiplicity *= max(n, 1)
                if multiplicity > max_elements:
                    raise ModelError(
                        f"{file}: <replicate> counts expand to more than {max_elements} "
                        "elements: not a robot model"
                    )
            if tag == "size" and element.get("memory") is not None:
                memory = memory_bytes(element.get("memory", ""))
                if not memory <= max_memory:
                    raise ModelError(
                        f"{file}: <size memory={element.get('memory')!r}>: at most 1G "
                        "(MuJoCo allocates it for every simulation)"
                    )
            if tag == "include":
                if depth >= max_depth:
                    raise ModelError(f"{file}: <include>s nested deeper than {max_depth}")
                target = file.parent / element.get("file", "")
                included = scan(target, f"{file}: <include>d file", depth + 1, asset_dirs)
                count += multiplicity * included
            elif element.get("file") is not None:  # mesh, texture, hfield, skin
                name = element.get("file", "")
                for base in [file.parent, *asset_dirs]:
                    candidate = base / name
                    if not candidate.exists():
                        continue
                    if not candidate.is_file():
                        raise ModelError(
                            f"{file}: <{tag} file={name!r}>: not a regular file (a directory, "
                            "device or pipe?)"
                        )
                    if candidate.stat().st_size > max_asset:
                        raise ModelError(
                            f"{file}: <{tag} file={name!r}>: larger than {max_asset >> 20} MiB"
                        )
            for child in element:
                count += walk(child, multiplicity)
                if count > max_elements:
                    raise ModelError(
                        f"{file}: more than {max_elements} elements: not a robot model"
                    )
            return count

        return walk(root, 1)

    path = _robot_path(robot)
    scan(path, "robot model", 0, [])
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # MuJoCo's parser raises ValueError with the XML error
        raise ModelError(f"{path}: cannot parse the MJCF: {exc}") from exc
    return spec, path


def _validate_spec(spec: mujoco.MjSpec, where: str) -> None:
    """Checks that need only the spec (before compiling)."""
    free = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1:
        raise ModelError(
            f"{where}: expected exactly one free joint (the floating base), found {len(free)}"
        )
    for j in spec.joints:
        if j.type == mujoco.mjtJoint.mjJNT_BALL:
            raise ModelError(f"{where}: joint {j.name!r} is a ball joint: use hinges (motors)")
    if len(spec.actuators) == 0:
        raise ModelError(f"{where}: the model has no actuators: add one <motor> per joint")
    free_name = free[0].name
    for a in spec.actuators:
        label = a.name or "(unnamed)"
        if a.trntype != mujoco.mjtTrn.mjTRN_JOINT:
            raise ModelError(f"{where}: actuator {label!r} must drive a joint (<motor joint=...>)")
        if free_name and a.target == free_name:
            raise ModelError(
                f"{where}: actuator {label!r} acts on the free joint {free_name!r}: nothing "
                "may actuate the floating base"
            )


def _validate_model(model: mujoco.MjModel, where: str) -> None:
    """Checks on the compiled model (actuator types, limits, joint coverage)."""
    free_joints = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    actuated = []
    for i in range(model.nu):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"#{i}"
        j = int(model.actuator_trnid[i, 0])
        if j in free_joints:
            raise ModelError(
                f"{where}: actuator {name!r} acts on the free joint: nothing may actuate the "
                "floating base"
            )
        if (
            model.actuator_gaintype[i] != mujoco.mjtGain.mjGAIN_FIXED
            or model.actuator_biastype[i] != mujoco.mjtBias.mjBIAS_NONE
            or model.actuator_dyntype[i] != mujoco.mjtDyn.mjDYN_NONE
        ):
            raise ModelError(
                f"{where}: actuator {name!r} is not a torque motor: zmpwalk computes joint "
                "torques, so use <motor> (no position/velocity servos, no activation dynamics), "
                'or convert the servos in a robot file: [conversion] actuators = "torque"'
            )
        low, high = model.actuator_ctrlrange[i]
        if not model.actuator_ctrllimited[i] or not (np.isfinite(low) and np.isfinite(high)):
            raise ModelError(
                f"{where}: actuator {name!r} has no torque limits: set ctrlrange (and "
                'ctrllimited="true") to the motor\'s peak torque'
            )
        if not low < 0.0 < high:
            raise ModelError(
                f"{where}: actuator {name!r} has ctrlrange [{low:g}, {high:g}]: it must contain 0"
            )
        if model.actuator_gainprm[i, 0] <= 0.0 or model.actuator_gear[i, 0] <= 0.0:
            raise ModelError(f"{where}: actuator {name!r} needs a positive gain and gear")
        actuated.append(j)
    if len(set(actuated)) != len(actuated):
        raise ModelError(f"{where}: a joint is driven by more than one actuator")
    for j in range(model.njnt):
        if j in free_joints:
            continue
        if j not in actuated:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
            raise ModelError(
                f"{where}: joint {name!r} has no motor: the posture controller needs every "
                "joint actuated"
            )
    g = model.opt.gravity
    if not (g[2] < 0.0 and abs(g[0]) < 1e-12 and abs(g[1]) < 1e-12):
        raise ModelError(f"{where}: gravity must point along −z, got {tuple(g)}")
    if not -100.0 <= g[2]:
        raise ModelError(f"{where}: gravity {g[2]:g} m/s²: at most 100 m/s² (Earth: 9.81)")
    if not 0.0 < model.opt.timestep <= 0.001:
        raise ModelError(f"{where}: timestep {model.opt.timestep:g} s: must be in (0, 1 ms]")
    # Absurd numbers compile but make the physics meaningless or blow it up: bound what a
    # legged robot on the ground can have (the bundled ones are far inside every bound).
    if not (model.opt.iterations <= 1000 and model.opt.ls_iterations <= 1000):
        raise ModelError(f"{where}: solver iterations above 1000: the loop would stall")
    ids = {
        "body": mujoco.mjtObj.mjOBJ_BODY,
        "geom": mujoco.mjtObj.mjOBJ_GEOM,
        "joint": mujoco.mjtObj.mjOBJ_JOINT,
        "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
    }

    def bounded(kind: str, values: np.ndarray, limit: float, what: str, low: float = -math.inf):
        rows = np.asarray(values, dtype=float).reshape(len(values), -1)
        bad = ~(np.isfinite(rows) & (rows <= limit) & (rows >= low)).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            name = mujoco.mj_id2name(model, ids[kind], i) or f"#{i}"
            raise ModelError(
                f"{where}: {kind} {name!r} has {what} {rows[i].tolist()}: expected finite "
                f"values in [{low:g}, {limit:g}]"
            )

    robot_geom = model.body_rootid[model.geom_bodyid] != 0  # geoms of moving bodies
    world_geom = ~robot_geom
    bounded("geom", np.where(robot_geom[:, None], model.geom_size, 0.0), 10.0, "size [m]", 0.0)
    bounded("geom", np.where(world_geom[:, None], model.geom_size, 0.0), 1e4, "size [m]", 0.0)
    bounded("geom", np.abs(model.geom_pos), 1e4, "position [m]")
    bounded("geom", model.geom_friction, 10.0, "friction", 0.0)
    bounded("body", np.abs(model.body_pos), 1e3, "position [m]")
    bounded("body", model.body_mass, 1e4, "mass [kg]", 0.0)
    bounded("body", model.body_inertia, 1e4, "inertia [kg·m²]", 0.0)
    mass = float(model.body_mass[1:].sum())
    if not 0.1 <= mass <= 1e4:
        raise ModelError(f"{where}: total mass {mass:g} kg: expected 0.1 kg to 10 t")
    bounded("joint", np.abs(model.jnt_range), 1e3, "range")
    dof_joint = model.dof_jntid
    for field, what in (
        (model.dof_damping, "damping"),
        (model.dof_armature, "armature"),
        (model.dof_frictionloss, "friction loss"),
    ):
        rows = np.zeros(model.njnt)
        np.maximum.at(rows, dof_joint, np.where(np.isfinite(field), field, np.inf))
        bounded("joint", rows, 1e4, what, 0.0)
    torque = np.abs(model.actuator_ctrlrange) * model.actuator_gear[:, :1]
    bounded("actuator", torque, 1e5, "peak torque [N·m]", 0.0)
    if not np.isfinite(model.qpos0).all() or not np.isfinite(model.key_qpos).all():
        raise ModelError(f"{where}: non-finite initial or keyframe joint positions")
    if model.narena > 1 << 30:
        raise ModelError(
            f"{where}: MuJoCo would allocate {model.narena >> 20} MiB per simulation (<size "
            "memory>): at most 1024 MiB"
        )


def _subtree(model: mujoco.MjModel, root: int) -> list[int]:
    return [b for b in range(model.nbody) if _is_descendant(model, b, root)]


def _is_descendant(model: mujoco.MjModel, body: int, root: int) -> bool:
    b = body
    while b > 0:
        if b == root:
            return True
        b = int(model.body_parentid[b])
    return root == 0


def _collides(model: mujoco.MjModel, g1: int, g2: int) -> bool:
    return bool(
        (model.geom_contype[g1] & model.geom_conaffinity[g2])
        or (model.geom_contype[g2] & model.geom_conaffinity[g1])
    )


def _index(model: mujoco.MjModel, description: RobotDescription, where: str) -> RobotIndex:
    """The description's names resolved to ids on ``model``."""

    def body_id(name: str) -> int:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if i < 0:
            raise ModelError(f"{where}: body {name!r} is missing")
        return i

    family = description.family
    if family is None:
        raise ModelError(
            f"{where}: {len(description.legs)} legs with "
            f"{', '.join(leg.contact.kind.value for leg in description.legs)} contacts: zmpwalk "
            "controls bipeds (two legs with box soles) and quadrupeds (four with point feet)"
        )
    feet, trunk_name, kind = description.feet, description.trunk, description.foot_kind
    free = int(np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0])
    base = int(model.jnt_bodyid[free])
    trunk = body_id(trunk_name)
    if not _is_descendant(model, trunk, base):
        raise ModelError(
            f"{where}: trunk {trunk_name!r} must be the floating base or one of its descendants"
        )
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, description.floor)
    if floor < 0:
        raise ModelError(f"{where}: the floor geom {description.floor!r} is missing")
    foot_bodies = tuple(body_id(n) for n in feet)
    foot_of_body = np.full(model.nbody, -1, dtype=int)
    for k, fb in enumerate(foot_bodies):
        if not _is_descendant(model, fb, base):
            raise ModelError(f"{where}: foot {feet[k]!r} is not part of the floating robot")
        for b in _subtree(model, fb):
            foot_of_body[b] = k
    robot_bodies = tuple(_subtree(model, base))
    ground = tuple(
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == 0 and (model.geom_contype[g] or model.geom_conaffinity[g])
    )
    foot_geoms = []
    contact_geoms = []
    want = mujoco.mjtGeom.mjGEOM_BOX if kind is FootKind.SOLE else mujoco.mjtGeom.mjGEOM_SPHERE
    for k, fb in enumerate(foot_bodies):
        geoms = tuple(
            g
            for g in range(model.ngeom)
            if foot_of_body[model.geom_bodyid[g]] == k and _collides(model, g, floor)
        )
        if not geoms:
            raise ModelError(
                f"{where}: foot {feet[k]!r} has no geom that collides with the floor "
                "(check contype/conaffinity)"
            )
        sole = contact_geom(model, description.legs[k])
        own = [g for g in geoms if g == sole and model.geom_bodyid[g] == fb
               and model.geom_type[g] == want]  # fmt: skip
        if not own:
            shape = "a box geom (the sole)" if kind is FootKind.SOLE else "a sphere geom"
            raise ModelError(f"{where}: foot body {feet[k]!r} needs {shape} touching the floor")
        foot_geoms.append(geoms)
        contact_geoms.append(own[0])
    nu = model.nu
    joint = model.actuator_trnid[:, 0].astype(int).copy()
    return RobotIndex(
        family=family,
        base_body=base,
        base_qpos=int(model.jnt_qposadr[free]),
        base_dof=int(model.jnt_dofadr[free]),
        trunk_body=trunk,
        foot_names=feet,
        foot_bodies=foot_bodies,
        foot_geoms=tuple(foot_geoms),
        contact_geoms=tuple(contact_geoms),
        foot_kind=kind,
        robot_bodies=robot_bodies,
        foot_of_body=foot_of_body,
        ground_geoms=ground,
        floor_geom=int(floor),
        actuator_names=tuple(
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"actuator{i}"
            for i in range(nu)
        ),
        actuator_joint=joint,
        actuator_qpos=model.jnt_qposadr[joint].astype(int).copy(),
        actuator_dof=model.jnt_dofadr[joint].astype(int).copy(),
        actuator_gear=model.actuator_gear[:, 0].copy(),
        ctrl_low=model.actuator_ctrlrange[:, 0].copy(),
        ctrl_high=model.actuator_ctrlrange[:, 1].copy(),
    )


def _compile(spec: mujoco.MjSpec, where: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as exc:  # MuJoCo's compiler raises ValueError with its message
        raise ModelError(f"{where}: MuJoCo cannot compile the model: {exc}") from exc


def _attr(obj: Any, name: str, default: Any = None) -> Any:
    return default if obj is None else getattr(obj, name, default)


def _apply_variation(
    spec: mujoco.MjSpec,
    model: mujoco.MjModel,
    description: RobotDescription,
    variation: Any,
    where: str,
) -> None:
    """Edit ``spec`` in place: sole size, masses/inertias (all, the trunk's), trunk CoM,
    friction."""
    sole_length = _attr(variation, "sole_length")
    sole_width = _attr(variation, "sole_width")
    feet = description.feet
    if sole_length is not None or sole_width is not None:
        if description.foot_kind is not FootKind.SOLE:
            raise ModelError(
                f"{where}: robot_variation.sole_length/sole_width apply to box soles; this "
                "robot has point feet"
            )
        for leg in description.legs:
            geoms = spec.body(leg.foot).geoms
            box = spec.geom(leg.contact.geom) if leg.contact.geom else geoms[leg.contact.index]
            if box is None or box.type != mujoco.mjtGeom.mjGEOM_BOX:
                raise ModelError(f"{where}: foot {leg.foot!r} has no box sole to resize")
            size = np.array(box.size, dtype=float)
            if sole_length is not None:
                size[0] = 0.5 * float(sole_length)
            if sole_width is not None:
                size[1] = 0.5 * float(sole_width)
            box.size = size
    mass_scale = float(_attr(variation, "mass_scale", 1.0))
    trunk_scale = float(_attr(variation, "trunk_mass_scale", 1.0))
    com_offset = np.asarray(_attr(variation, "com_offset", (0.0, 0.0, 0.0)), dtype=float)
    if mass_scale != 1.0 or trunk_scale != 1.0 or np.any(com_offset != 0.0):
        trunk_name = description.trunk
        # Freeze the compiled inertial of every body into the spec, then scale it: mass and
        # inertia scale together (a uniform density error), the trunk's by trunk_mass_scale
        # on top (a payload at its CoM); the trunk's CoM moves by com_offset.
        for b in range(1, model.nbody):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
            body = spec.body(name) if name else None
            if body is None:
                raise ModelError(
                    f"{where}: mass_scale/trunk_mass_scale/com_offset need every body named"
                )
            scale = mass_scale * (trunk_scale if name == trunk_name else 1.0)
            body.explicitinertial = True
            body.mass = float(model.body_mass[b]) * scale
            body.inertia = model.body_inertia[b] * scale
            body.fullinertia = np.full(6, np.nan)
            body.ipos = model.body_ipos[b] + (com_offset if name == trunk_name else 0.0)
            body.iquat = model.body_iquat[b]
        for g in spec.geoms:  # the geoms' masses are now folded into the explicit inertials
            g.mass = 0.0
            g.density = 0.0
    friction = _attr(variation, "friction")
    if friction is not None:
        # MuJoCo combines the two geoms' friction by taking the maximum, so the feet and the
        # ground both get the value: then it is the contact's friction.
        for foot in feet:
            for g in spec.body(foot).geoms:
                g.friction = [float(friction), g.friction[1], g.friction[2]]
        for g in spec.worldbody.geoms:
            g.friction = [float(friction), g.friction[1], g.friction[2]]


def _apply_terrain(spec: mujoco.MjSpec, terrain: Any, floor_name: str) -> None:
    """Tilt the floor (slope, uphill along +x) and add a step (a box, edge at step_x)."""
    slope = math.radians(float(_attr(terrain, "slope", 0.0)))
    height = float(_attr(terrain, "step_height", 0.0))
    step_x = float(_attr(terrain, "step_x", 1.0))
    # rotation about −y by the slope: the plane's x axis becomes (cos, 0, sin), uphill along +x
    quat = np.array([math.cos(-slope / 2), 0.0, math.sin(-slope / 2), 0.0])
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    rot = rot.reshape(3, 3)
    floor = spec.geom(floor_name)
    if slope != 0.0:
        floor.quat = quat
    if height == 0.0:
        return
    half_len = 20.0
    if height > 0.0:  # a step up: a box standing on the floor beyond step_x
        center = np.array([step_x + half_len, 0.0, 0.5 * height])
    else:  # a step down: the floor drops by |h| and a box keeps z = 0 before step_x
        floor.pos = rot @ np.array([0.0, 0.0, height])
        center = np.array([step_x - half_len, 0.0, 0.5 * height])
    step = spec.worldbody.add_geom()
    step.name = STEP
    step.type = mujoco.mjtGeom.mjGEOM_BOX
    step.size = [half_len, 20.0, 0.5 * abs(height)]
    step.pos = rot @ center
    step.quat = quat
    step.contype = floor.contype
    step.conaffinity = floor.conaffinity
    step.condim = floor.condim
    step.friction = floor.friction
    step.rgba = [0.75, 0.7, 0.65, 1.0]


def build_model(
    robot: str | os.PathLike, variation: Any = None, terrain: Any = None
) -> mujoco.MjModel:
    """Compile a robot with a robot variation and terrain applied through ``MjSpec``.

    Args:
        robot: Bundled robot name (``"biped"``, ``"quadruped"``), an MJCF path, or a robot
            file (``.toml``, :mod:`zmpwalk.robot_file`).
        variation: Object with the ``robot_variation`` fields (``sole_length``, ``sole_width``,
            ``mass_scale``, ``com_offset``, ``friction``); None keeps the model as authored.
        terrain: Object with ``slope`` [deg], ``step_height`` [m], ``step_x`` [m]; None: flat.

    Raises:
        ModelError: The model is malformed, incompatible, or the variation does not apply.
    """
    return load_robot(robot, variation, terrain).model


def load_robot(robot: str | os.PathLike, variation: Any = None, terrain: Any = None) -> Robot:
    """Load, validate, describe, vary and compile a robot; see :func:`build_model` for the
    arguments."""
    description, spec, nominal, _ = _described(robot)
    where = description.model
    if variation is not None or terrain is not None:
        _apply_variation(spec, nominal, description, variation, where)
        _apply_terrain(spec, terrain, description.floor)
        model = _compile(spec, where)
    else:
        model = nominal
    return Robot(model, source=where, description=description)


def load_description(
    robot: str | os.PathLike, notes: list[str] | None = None
) -> RobotDescription:
    """The robot description of a bundled robot, an MJCF file or a robot file (``.toml``),
    after validating the model.

    Args:
        robot: As :func:`build_model`'s.
        notes: If given, receives what was inferred (``zmpwalk robot init`` prints it).

    Raises:
        ModelError: The model is malformed or cannot be described.
        RobotFileError: The robot file is invalid (a ModelError too).
    """
    description, _, _, inferred = _described(robot)
    if notes is not None:
        notes.extend(inferred)
    return description


def _described(
    robot: str | os.PathLike,
) -> tuple[RobotDescription, mujoco.MjSpec, mujoco.MjModel, list[str]]:
    """The description, the validated spec, its compiled model, and the inference's notes."""
    from zmpwalk.robot_conversion import convert
    from zmpwalk.robot_file import load_robot_file
    from zmpwalk.robot_inference import describe

    source = _robot_path(robot)  # a bundled name resolves to an MJCF or a robot file
    robot_file = load_robot_file(source) if is_robot_file(source) else None
    spec, path = load_spec(robot_file.model if robot_file else source)
    where = str(path)
    converted = []
    if robot_file is not None and robot_file.conversion is not None:
        converted = convert(spec, robot_file.conversion, where)
    _validate_spec(spec, where)
    model = _compile(spec, where)
    _validate_model(model, where)
    description, notes = describe(model, where, robot_file)
    notes = [*(f"conversion: {line}" for line in converted), *notes]
    _index(model, description, where)  # fail on the description's names before any edit
    return description, spec, model, notes


class Robot:
    """A compiled robot model with its description, its id index and physical quantities.

    ``description`` (:class:`~zmpwalk.robot_description.RobotDescription`) names the trunk,
    legs and feet; ``index`` has their ids on ``model``. Feet are addressed by index, leg name
    (``"left"``, ``"FL"``) or foot body name.

    The methods read an ``MjData`` whose kinematics are current (after ``mj_forward`` or
    ``mj_kinematics`` + ``mj_comPos``).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        source: str = "<model>",
        description: RobotDescription | None = None,
    ):
        if description is None:  # a compiled model alone (a run's model.mjb): infer it
            from zmpwalk.robot_inference import describe

            description, _ = describe(model, source)
        else:  # the contact sizes of this model (a sole_length/sole_width variant's)
            description = _contact_sizes(description, model)
        self.model = model
        self.source = source
        self.description = description
        self.index = _index(model, description, source)
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, description.stance_key)
        self._stand_key = int(key) if description.stance_key else -1
        # foot_positions' inputs
        geoms = np.array(self.index.contact_geoms, dtype=np.int64)
        sole = self.index.foot_kind is FootKind.SOLE
        self.foot_points = FootPoints(geoms, model.geom_size[geoms, 2 if sole else 0].copy(), sole)

    @property
    def family(self) -> str:
        return self.index.family

    @property
    def foot_names(self) -> tuple[str, ...]:
        return self.index.foot_names

    def total_mass(self) -> float:
        """Mass of the robot (the floating base's subtree) [kg]."""
        return float(self.model.body_subtreemass[self.index.base_body])

    def weight(self) -> float:
        """Robot weight m·|g| [N]."""
        return self.total_mass() * float(np.linalg.norm(self.model.opt.gravity))

    def com_position(self, data: mujoco.MjData) -> NDArray[np.float64]:
        """(3,) [m] robot centre of mass in the world."""
        return data.subtree_com[self.index.base_body].copy()

    def com_velocity(self, data: mujoco.MjData) -> NDArray[np.float64]:
        """(3,) [m/s] CoM velocity (the Jacobian of the subtree CoM times qvel)."""
        jac = np.zeros((3, self.model.nv))
        mujoco.mj_jacSubtreeCom(self.model, data, jac, self.index.base_body)
        return jac @ data.qvel

    def momentum(self, data: mujoco.MjData) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """CoM velocity (3,) [m/s] and centroidal angular momentum (3,) [kg·m²/s].

        Calls ``mj_subtreeVel`` (which writes only ``data.subtree_*``); the angular momentum is
        about the robot's CoM, world axes.
        """
        mujoco.mj_subtreeVel(self.model, data)
        b = self.index.base_body
        return data.subtree_linvel[b].copy(), data.subtree_angmom[b].copy()

    def foot_pose(self, data: mujoco.MjData, foot: int | str) -> FootPose:
        """Pose of a foot's contact frame (sole bottom centre, or sphere's lowest point)."""
        k = self._foot(foot)
        g = self.index.contact_geoms[k]
        rot = data.geom_xmat[g].reshape(3, 3).copy()
        if self.index.foot_kind is FootKind.SOLE:
            pos = data.geom_xpos[g] - rot[:, 2] * self.model.geom_size[g, 2]
        else:
            pos = data.geom_xpos[g] - np.array([0.0, 0.0, self.model.geom_size[g, 0]])
        return FootPose(position=pos, rotation=rot)

    def foot_positions(
        self, data: mujoco.MjData, out: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """(nfeet, 3) [m] every foot's ``foot_pose(data, k).position`` at once (same values).

        Args:
            data: MuJoCo data with current kinematics.
            out: Optional (nfeet, 3) array to write into (the control loop's log row).
        """
        if out is None:
            out = np.empty((self.index.nfeet, 3))
        write_foot_positions(data.geom_xpos, data.geom_xmat, *self.foot_points, out)
        return out

    def sole_corners(self, data: mujoco.MjData, foot: int | str) -> NDArray[np.float64]:
        """World corners of a foot's bottom face: (4, 3) for a box sole, (1, 3) for a point."""
        k = self._foot(foot)
        g = self.index.contact_geoms[k]
        if self.index.foot_kind is FootKind.POINT:
            return self.foot_pose(data, k).position[None, :]
        rot = data.geom_xmat[g].reshape(3, 3)
        hx, hy, hz = self.model.geom_size[g]
        local = np.array([[hx, hy, -hz], [-hx, hy, -hz], [-hx, -hy, -hz], [hx, -hy, -hz]])
        return data.geom_xpos[g] + local @ rot.T

    def sole_size(self, foot: int | str = 0) -> NDArray[np.float64]:
        """(2,) [m] length and width of a box sole (zeros for point feet)."""
        g = self.index.contact_geoms[self._foot(foot)]
        if self.index.foot_kind is FootKind.POINT:
            return np.zeros(2)
        return 2.0 * self.model.geom_size[g, :2].copy()

    def trunk_tilt(self, data: mujoco.MjData) -> float:
        """Angle [rad] between the trunk's z axis and the world's vertical."""
        z = data.xmat[self.index.trunk_body].reshape(3, 3)[:, 2]
        return float(np.arccos(np.clip(z[2], -1.0, 1.0)))

    def joint_positions(self, data: mujoco.MjData) -> NDArray[np.float64]:
        """(nu,) [rad] positions of the actuated joints, in actuator order."""
        return data.qpos[self.index.actuator_qpos].copy()

    def joint_velocities(self, data: mujoco.MjData) -> NDArray[np.float64]:
        """(nu,) [rad/s] velocities of the actuated joints, in actuator order."""
        return data.qvel[self.index.actuator_dof].copy()

    def stand_qpos(self) -> NDArray[np.float64]:
        """(nq,) the description's stance keyframe (or qpos0 without one)."""
        if self._stand_key >= 0:
            return self.model.key_qpos[self._stand_key].copy()
        return self.model.qpos0.copy()

    def _foot(self, foot: int | str) -> int:
        """A foot's index from its index, its leg's name or its body's name."""
        if isinstance(foot, str):
            if foot in self.description.leg_names:
                return self.description.leg_names.index(foot)
            try:
                return self.index.foot_names.index(foot)
            except ValueError:
                raise KeyError(
                    f"unknown foot {foot!r}: expected a leg ("
                    f"{', '.join(self.description.leg_names)}) or a foot body "
                    f"({', '.join(self.foot_names)})"
                ) from None
        return int(foot)


def contact_geom(model: mujoco.MjModel, leg: Leg) -> int:
    """The id of a leg's contact geom on ``model`` (by name, or by its position on the foot
    body when unnamed).

    Raises:
        ModelError: The model has no such geom.
    """
    contact = leg.contact
    if contact.geom:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, contact.geom)
    else:
        foot = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, leg.foot)
        ok = foot >= 0 and contact.index < model.body_geomnum[foot]
        g = int(model.body_geomadr[foot]) + contact.index if ok else -1
    if g < 0:
        shown = contact.geom or f"#{contact.index} of {leg.foot!r}"
        raise ModelError(f"leg {leg.name!r}: the model has no contact geom {shown}")
    return g


def _contact_sizes(description: RobotDescription, model: mujoco.MjModel) -> RobotDescription:
    """``description`` with each foot's contact size read from ``model``."""
    legs = []
    for leg in description.legs:
        g = contact_geom(model, leg)
        size = model.geom_size[g] if leg.contact.kind is FootKind.SOLE else model.geom_size[g, :1]
        contact = replace(leg.contact, size=tuple(float(v) for v in size))
        legs.append(replace(leg, contact=contact))
    return replace(description, legs=tuple(legs))


class FootPoints(NamedTuple):
    """Where each foot's contact point (:meth:`Robot.foot_pose`'s position) is on its contact
    geom: the arguments of :func:`write_foot_positions` after the geoms' poses."""

    geoms: NDArray[np.int64]  # (nfeet,) each foot's contact geom
    depth: NDArray[np.float64]  # (nfeet,) [m] below the centre: the sole's half height, or radius
    sole: bool  # box soles: the depth along the geom's z axis (spheres: along the world's)


@numba.njit(cache=True)
def write_foot_positions(geom_xpos, geom_xmat, geoms, depth, sole, out):
    """Robot.foot_pose's positions of every foot into out (nfeet, 3), the same operations:
    each geom's centre minus its z axis (sole) or minus e_z (sphere) times depth (nfeet,);
    compiled, as :meth:`Robot.foot_positions` and the control loop's logging call it every
    tick (the loop with its :attr:`Robot.foot_points`)."""
    for k in range(geoms.shape[0]):
        g = geoms[k]
        h = depth[k]
        if sole:  # minus the sole's z axis (rot[:, 2]) times its half height
            out[k, 0] = geom_xpos[g, 0] - geom_xmat[g, 2] * h
            out[k, 1] = geom_xpos[g, 1] - geom_xmat[g, 5] * h
            out[k, 2] = geom_xpos[g, 2] - geom_xmat[g, 8] * h
        else:  # minus (0, 0, radius)
            out[k, 0] = geom_xpos[g, 0] - 0.0
            out[k, 1] = geom_xpos[g, 1] - 0.0
            out[k, 2] = geom_xpos[g, 2] - h

