"""The compiled Jacobians (:mod:`zmpwalk._jacobian_kernels`) against the MuJoCo functions they
replace: mj_jac, mj_jacDot and mj_jacSubtreeCom, up to rounding."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tolerances import assert_close
from zmpwalk._jacobian_kernels import (
    JAC_COM,
    JACP,
    JACP_DOT,
    JACR,
    JACR_DOT,
    jacobians,
    model_tables,
)
from zmpwalk.robot import load_robot
from zmpwalk.walking import control_kinematics

KINDS = (JACP, JACR, JACP_DOT, JACR_DOT, JAC_COM)

# what the robots lack: a ball joint, slide and hinge dofs, welded bodies, a second tree (its
# own root and subtree CoM) and a body fixed to the world
OTHER_JOINTS = """
<mujoco>
  <worldbody>
    <body name="fixed" pos="0 0 1"><geom size=".1"/></body>
    <body name="a" pos="0 0 1">
      <freejoint/><geom size=".1" mass="2"/>
      <body name="b" pos=".2 0 0">
        <joint type="ball"/><geom size=".05" mass=".7"/>
        <body name="welded" pos=".1 .1 0"><geom size=".04" mass=".3"/>
          <body name="c" pos="0 .2 0">
            <joint type="slide" axis="1 1 0"/><joint type="hinge" axis="0 1 1"/>
            <geom size=".03" mass=".4"/>
          </body>
        </body>
      </body>
      <body name="d" pos="-.2 0 0"><joint type="hinge" axis="1 0 0"/><geom size=".05"/></body>
    </body>
    <body name="e" pos="1 0 0">
      <joint type="ball"/><geom size=".1" mass="1.5"/>
      <body name="f" pos="0 0 .3"><joint type="slide" axis="0 0 1"/><geom size=".1"/></body>
    </body>
  </worldbody>
</mujoco>
"""


def data_arrays(data: mujoco.MjData):
    """The MjData arrays :func:`jacobians` reads, in its order."""
    return data.cdof, data.cdof_dot, data.cvel, data.subtree_com, data.xipos


def mujoco_jacobians(model, data, point, body):
    """(5, 3, nv) mj_jac's jacp and jacr, mj_jacDot's, mj_jacSubtreeCom's (KINDS' order)."""
    want = np.zeros((5, 3, model.nv))
    mujoco.mj_jac(model, data, want[0], want[1], point, body)
    mujoco.mj_jacDot(model, data, want[2], want[3], point, body)
    mujoco.mj_jacSubtreeCom(model, data, want[4], body)
    return want


def random_states(model, stand, rng, n):
    """n MjData at random postures about stand (nq,) (the floating base moved and turned, the
    joints bent) and random velocities, after the controllers' kinematics pass."""
    data = mujoco.MjData(model)
    for _ in range(n):
        data.qpos[:] = stand + 0.3 * rng.normal(size=model.nq)
        mujoco.mj_normalizeQuat(model, data.qpos)
        data.qvel[:] = 2.0 * rng.normal(size=model.nv)  # [rad/s], [m/s]: far from zero
        control_kinematics(model, data)
        yield data


@pytest.mark.parametrize("name", ["biped", "quadruped", "other joints"])
def test_every_body_is_mujocos_to_the_bit(name):
    if name == "other joints":
        model = mujoco.MjModel.from_xml_string(OTHER_JOINTS)
        stand = model.qpos0
    else:
        robot = load_robot(name)
        model, stand = robot.model, robot.stand_qpos()
    nbody, nv = model.nbody, model.nv
    # every body (the world's, dof-less, and the quadruped's welded feet among them), all five
    # quantities each, in one call
    requests = np.zeros((nbody, 6), dtype=np.int64)
    requests[:, 0] = np.arange(nbody)
    for j, kind in enumerate(KINDS):
        requests[:, kind] = 15 * np.arange(nbody) + 3 * j
    model_arrays = model_tables(model)
    rng = np.random.default_rng(0)
    for data in random_states(model, stand, rng, 40):
        points = data.xpos + 0.2 * rng.normal(size=(nbody, 3))  # (nbody, 3) off the origins
        out = np.full((15 * nbody, nv), np.nan)
        jacobians(requests, points, out, *model_arrays, *data_arrays(data))
        got = out.reshape(nbody, 5, 3, nv)
        for body in range(nbody):
            want = mujoco_jacobians(model, data, points[body], body)
            assert_close(got[body], want, err_msg=f"{name} body {body}")


def test_only_the_requested_rows_are_written():
    robot = load_robot("biped")
    model = robot.model
    idx = robot.index
    nv = model.nv
    data = next(random_states(model, robot.stand_qpos(), np.random.default_rng(1), 1))
    trunk, base = idx.trunk_body, idx.base_body
    foot = int(model.geom_bodyid[idx.contact_geoms[0]])
    # a biped tick's mix: a sole's J and J̇, the trunk's rotation rows, the base's CoM
    requests = np.array([[foot, 0, 3, 6, 9, -1],
                         [trunk, -1, 12, -1, 15, -1],
                         [base, -1, -1, -1, -1, 18]])  # fmt: skip
    points = np.array([data.xpos[foot] + 0.05, data.xpos[trunk], np.full(3, np.nan)])
    out = np.full((24, nv), np.nan)
    jacobians(requests, points, out, *model_tables(model), *data_arrays(data))
    sole = mujoco_jacobians(model, data, points[0], foot)
    assert_close(out[:12].reshape(4, 3, nv), sole[:4])
    tr = mujoco_jacobians(model, data, points[1], trunk)
    assert_close(out[12:18].reshape(2, 3, nv), tr[[1, 3]])
    # the subtree CoM ignores its point (NaN here)
    assert_close(out[18:21], mujoco_jacobians(model, data, points[1], base)[4])
    assert np.isnan(out[21:]).all()  # rows no request named are untouched
