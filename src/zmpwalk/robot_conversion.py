"""Load-time conversion of a published model into one zmpwalk can control, with ``mujoco.MjSpec``.

Published models (MuJoCo Menagerie's, for instance) drive their joints with position servos and
step the physics at 2 ms; zmpwalk computes joint torques itself and steps at 1 ms or less. A
robot file's ``[conversion]`` table says what to change, and :func:`convert` changes it on the
spec before it is compiled, so the vendored MJCF stays as published:

- ``actuators = "torque"``: every servo (position, velocity, or any actuator with a bias or a
  gain other than a fixed one) becomes a torque motor, ``τ = gear · ctrl``, within the model's
  own force range: the actuator's ``forcerange`` when it is limited, else the joint's
  ``actuatorfrcrange``; ``ctrlrange = [τ_low, τ_high] / gear``. No limit is raised. Keyframe
  controls (servo set-points) are zeroed, as they would now be torques. Motors are kept as
  they are (their ``ctrlrange`` is their torque range already).
- ``timestep``: the physics step [s], in (0, 1 ms].

Everything else (masses, joint damping, armature, friction loss, contacts, self-collision) is
the model's own.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from zmpwalk.errors import ModelError

__all__ = ["ACTUATOR_CONVERSIONS", "Conversion", "convert"]

ACTUATOR_CONVERSIONS = ("torque",)
MAX_TIMESTEP = 0.001  # [s] zmpwalk's physics step bound (the model validation's)


@dataclass(frozen=True)
class Conversion:
    """What to change in a model at load time (a robot file's ``[conversion]``).

    Attributes:
        actuators: ``"torque"``: servos become torque motors within their force range;
            None: the actuators are kept (they must be motors already).
        timestep: Physics step [s] in (0, 1 ms]; None: the model's.
    """

    actuators: str | None = None
    timestep: float | None = None


def _is_motor(model: mujoco.MjModel, i: int) -> bool:
    return bool(
        model.actuator_gaintype[i] == mujoco.mjtGain.mjGAIN_FIXED
        and model.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_NONE
        and model.actuator_dyntype[i] == mujoco.mjtDyn.mjDYN_NONE
    )


def convert(spec: mujoco.MjSpec, conversion: Conversion, where: str) -> list[str]:
    """Apply ``conversion`` to ``spec`` in place; returns what was changed (one line each).

    Raises:
        ModelError: The model does not compile, or a servo has no force range to become a
            motor's torque limit.
    """
    notes: list[str] = []
    if conversion.timestep is not None:
        notes.append(
            f"physics timestep {spec.option.timestep:g} s -> {conversion.timestep:g} s"
        )
        spec.option.timestep = conversion.timestep
    if conversion.actuators != "torque":
        return notes
    try:
        model = spec.compile()  # the resolved ranges (defaults classes, autolimits)
    except Exception as exc:  # MuJoCo's compiler raises ValueError with its message
        raise ModelError(f"{where}: cannot compile the MJCF: {exc}") from exc
    converted = []
    for i, actuator in enumerate(spec.actuators):
        if _is_motor(model, i):
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"#{i}"
        joint = int(model.actuator_trnid[i, 0])
        if model.actuator_forcelimited[i]:
            torque = model.actuator_forcerange[i].copy()
        elif model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT and model.jnt_actfrclimited[
            joint
        ]:
            torque = model.jnt_actfrcrange[joint].copy()
        else:
            raise ModelError(
                f"{where}: actuator {name!r} is a servo without a force range (forcerange or "
                "the joint's actuatorfrcrange): conversion.actuators = \"torque\" needs one as "
                "the motor's torque limit"
            )
        gear = float(model.actuator_gear[i, 0])
        if not gear > 0.0:
            raise ModelError(f"{where}: actuator {name!r} needs a positive gear")
        actuator.set_to_motor()
        actuator.inheritrange = 0
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.ctrlrange = torque / gear
        converted.append(f"{name} ±{np.max(np.abs(torque)):g}")
    if converted:
        for key in spec.keys:  # servo set-points would be read as torques
            if len(key.ctrl):
                key.ctrl = np.zeros(len(key.ctrl))
        notes.append(
            f"{len(converted)} servos -> torque motors [N·m]: " + ", ".join(converted)
        )
    return notes
