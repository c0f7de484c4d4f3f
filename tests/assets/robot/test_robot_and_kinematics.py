"""The URDF-derived description and the numpy FK agree with MuJoCo's compiled model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_NAMES, JOINT_UPPER, NOMINAL_POSE
from quadmimic.assets.robot.kinematics import com_velocity, forward_kinematics
from quadmimic.assets.robot.model import load_robot
from quadmimic.assets.robot.rotations import quat_normalize
from quadmimic.assets.robot.urdf import AssetNotFoundError, a1_urdf_path
from quadmimic.envs.backends.mujoco_model import FOOT_GEOMS, MujocoModelSpec, build_model


@pytest.fixture(scope="module")
def model():
    return build_model(MujocoModelSpec(timestep=0.002, friction=0.8, kp=50.0, kd=2.0))


def test_joint_order_and_paper_constants():
    assert JOINT_NAMES[:3] == ("FR_hip_joint", "FR_upper_joint", "FR_lower_joint")
    assert [n[:2] for n in JOINT_NAMES[::3]] == ["FR", "FL", "RR", "RL"]
    assert np.all(JOINT_LOWER <= NOMINAL_POSE) and np.all(NOMINAL_POSE <= JOINT_UPPER)


def test_description_comes_from_the_urdf(model):
    robot = load_robot()
    assert robot.urdf_path == a1_urdf_path()
    assert robot.total_mass == pytest.approx(model.body_mass.sum())
    assert robot.effort_limit.tolist() == [20.0, 55.0, 55.0] * 4
    np.testing.assert_allclose(model.actuator_forcerange[:, 1], robot.effort_limit)
    assert robot.foot_radius == 0.02


def test_actuators_are_pd_with_the_papers_gains(model):
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], 50.0)
    np.testing.assert_allclose(model.actuator_biasprm[:, :3], np.tile([0.0, -50.0, -2.0], (12, 1)))
    assert model.opt.timestep == 0.002


def test_urdf_override_must_exist(monkeypatch, tmp_path):
    monkeypatch.setenv("QUADMIMIC_A1_URDF", str(tmp_path / "missing.urdf"))
    with pytest.raises(AssetNotFoundError, match="does not name a file"):
        a1_urdf_path()


def test_fk_and_com_velocity_match_mujoco(model):
    robot = load_robot()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    n = 20
    base_pos = rng.normal(size=(n, 3))
    base_quat = quat_normalize(rng.normal(size=(n, 4)))
    joint_pos = rng.uniform(JOINT_LOWER, JOINT_UPPER, size=(n, 12))
    qvel = rng.normal(size=(n, 18))
    kin = forward_kinematics(robot, base_pos, base_quat, joint_pos)
    ang_world = np.einsum("nij,nj->ni", kin.base_rot, qvel[:, 3:6])
    com_vel = com_velocity(robot, kin, base_pos, qvel[:, :3], ang_world, qvel[:, 6:])
    foot_ids = [model.geom(name).id for name in FOOT_GEOMS]
    for i in range(n):
        data.qpos[:] = np.concatenate([base_pos[i], base_quat[i], joint_pos[i]])
        data.qvel[:] = qvel[i]
        mujoco.mj_forward(model, data)
        mujoco.mj_subtreeVel(model, data)
        trunk = model.body("trunk").id
        np.testing.assert_allclose(kin.com[i], data.subtree_com[trunk], atol=1e-12)
        np.testing.assert_allclose(com_vel[i], data.subtree_linvel[trunk], atol=1e-12)
        np.testing.assert_allclose(kin.feet[i], data.geom_xpos[foot_ids], atol=1e-12)
        np.testing.assert_allclose(kin.base_rot[i], data.xmat[trunk].reshape(3, 3), atol=1e-12)


def test_the_written_out_rotation_is_einsums_bit_for_bit():
    """FK's float64 path writes ``einsum("nlij,lj->nli")`` out in the order numpy's SIMD
    loop sums it: every generated dataset, the real clips and the envs' numpy FK depend on
    the two giving the same bits (a numpy whose einsum sums otherwise fails here)."""
    from quadmimic.assets.robot.kinematics import _rotate, foot_positions

    rng = np.random.default_rng(5)
    robot = load_robot()
    for n in (1, 2, 7, 300):
        frames = rng.normal(size=(n, 4, 3, 3))
        shared = np.broadcast_to(rng.normal(size=(n, 1, 3, 3)), (n, 4, 3, 3))
        for rot in (frames, shared, np.zeros((n, 4, 3, 3))):
            for table in (robot.joint_origin[:, 1], robot.foot_offset, rng.normal(size=(4, 3))):
                written = _rotate(np, rot, table)
                assert written.tobytes() == np.einsum("nlij,lj->nli", rot, table).tobytes()
        quat = quat_normalize(rng.normal(size=(n, 4)))
        pos, joints = rng.normal(size=(n, 3)), NOMINAL_POSE + rng.normal(0, 0.4, (n, 12))
        feet = forward_kinematics(robot, pos, quat, joints).feet
        assert foot_positions(robot, pos, quat, joints).tobytes() == feet.tobytes()
