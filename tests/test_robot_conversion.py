"""Load-time conversion of the published models (robot files' ``[conversion]``): servos become
torque motors within the model's own force range, the physics step is the file's, everything
else is the published model's; bundled names resolve to the robot files."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from zmpwalk import resources
from zmpwalk.robot import load_robot
from zmpwalk.robot_file import RobotFileError

ROBOTS = Path(__file__).resolve().parents[1] / "assets" / "robots"
PUBLISHED = {  # bundled name -> the published MJCF (without a floor: the scene adds it)
    "go2": "unitree_go2/go2.xml",
    "berkeley_humanoid": "berkeley_humanoid/berkeley_humanoid.xml",
    "booster_t1": "booster_t1/t1.xml",
}


def published(name: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(ROBOTS / PUBLISHED[name]))


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_bundled_names_resolve_to_their_robot_files(name):
    assert name in resources.bundled_robot_names()
    assert resources.bundled_robot(name) == resources.data_dir("assets") / "robots" / f"{name}.toml"


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_actuators_are_torque_motors_within_the_published_force_range(name):
    source = published(name)
    model = load_robot(name).model
    assert model.nu == source.nu
    assert model.opt.timestep == 0.0005
    for i in range(model.nu):
        assert model.actuator_gaintype[i] == mujoco.mjtGain.mjGAIN_FIXED
        assert model.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_NONE
        assert model.actuator_gainprm[i, 0] == 1.0 and model.actuator_ctrllimited[i]
        j = source.actuator_trnid[i, 0]
        if source.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_NONE:  # a motor: as published
            expected = source.actuator_ctrlrange[i] * source.actuator_gear[i, 0]
        else:  # a servo: the joint's published actuator force range, never raised
            assert source.jnt_actfrclimited[j]
            expected = source.jnt_actfrcrange[j]
        np.testing.assert_array_equal(
            model.actuator_ctrlrange[i] * model.actuator_gear[i, 0], expected
        )


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_the_rest_is_the_published_model(name):
    """Masses, joints, contacts and self-collision are the published ones (the scene adds only
    the floor plane, one geom, and a light)."""
    source = published(name)
    model = load_robot(name).model
    assert (model.nq, model.nv, model.nbody) == (source.nq, source.nv, source.nbody)
    np.testing.assert_array_equal(model.body_mass, source.body_mass)
    np.testing.assert_array_equal(model.dof_damping, source.dof_damping)
    np.testing.assert_array_equal(model.dof_armature, source.dof_armature)
    np.testing.assert_array_equal(model.dof_frictionloss, source.dof_frictionloss)
    np.testing.assert_array_equal(model.jnt_range, source.jnt_range)
    assert model.ngeom == source.ngeom + 1  # the scene's floor
    np.testing.assert_array_equal(model.geom_contype[1:], source.geom_contype)
    np.testing.assert_array_equal(model.geom_conaffinity[1:], source.geom_conaffinity)
    np.testing.assert_array_equal(model.key_qpos, source.key_qpos)
    if source.actuator_biastype.any():  # servos: their set-points would be torques now
        assert not model.key_ctrl.any()


def test_servos_without_conversion_are_refused(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(f'model = "{ROBOTS / "berkeley_humanoid" / "scene.xml"}"\n'
                    "[conversion]\ntimestep = 0.0005\n")  # fmt: skip
    with pytest.raises(Exception, match="is not a torque motor"):
        load_robot(path)


@pytest.mark.parametrize(
    "text, key, fragment",
    [
        ("[conversion]\nactuators = 'position'\n", "conversion.actuators", "expected \"torque\""),
        ("[conversion]\ntimestep = 0.002\n", "conversion.timestep", "in (0, 0.001] s"),
        ("[conversion]\ntimestep = 'fast'\n", "conversion.timestep", "expected a number"),
        ("[conversion]\nsolver = 'newton'\n", "conversion.solver",
         "allowed in [conversion] are actuators, timestep"),
        ("conversion = 1\n", "conversion", "expected a table"),
    ],
)  # fmt: skip
def test_conversion_errors_name_the_file_and_the_key(tmp_path, text, key, fragment):
    path = tmp_path / "robot.toml"
    path.write_text(f'model = "{ROBOTS / "unitree_go2" / "scene.xml"}"\n{text}')
    with pytest.raises(RobotFileError) as err:
        load_robot(path)
    assert err.value.key == key and fragment in str(err.value)
