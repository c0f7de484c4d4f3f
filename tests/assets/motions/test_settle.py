"""The settle of a held pose on the PD servos: the simulator's servos, and what it measures."""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np
import pytest

from quadmimic.assets.motions.builtin import stand_clip
from quadmimic.assets.motions.feasibility import collision_model, pose_contacts, sagged_pose
from quadmimic.assets.motions.settle import ServoModel, servo_model, settled_clearance
from quadmimic.assets.robot.ik import leg_ik
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.assets.robot.model import load_robot
from quadmimic.assets.robot.rotations import quat_to_matrix
from quadmimic.envs.backends.mujoco_model import MujocoModelSpec, build_model
from quadmimic.envs.config import SimConfig


def test_the_servo_model_is_the_simulators():
    """Defaults are the env's SimConfig, and the compiled servos, contact and options match
    the env's MuJoCo model (this module cannot read envs, so a test holds them equal)."""
    sim = SimConfig()
    servos = ServoModel()
    for name in ("kp", "kd", "timestep", "friction", "contact_timeconst"):
        assert getattr(servos, name) == getattr(sim, name), name
    mine, _ = servo_model(servos)
    env = build_model(MujocoModelSpec.of(sim))
    assert mine.opt.timestep == env.opt.timestep and mine.opt.integrator == env.opt.integrator
    for key in ("actuator_gainprm", "actuator_biasprm", "actuator_forcerange", "body_mass"):
        np.testing.assert_array_equal(getattr(mine, key), getattr(env, key), err_msg=key)
    floor = env.geom("floor").id
    np.testing.assert_array_equal(mine.geom_solref[floor], env.geom_solref[floor])
    np.testing.assert_array_equal(mine.geom_friction[floor], env.geom_friction[floor])


def test_a_nominal_stand_settles_clear_and_a_dog_s_crouch_tips_over():
    stand = stand_clip(duration=0.1)
    pose = stand.root_pos[:1], stand.root_quat[:1], stand.joint_pos[:1]
    checked = collision_model().checked
    static = pose_contacts(*pose).clearance[0, checked].min()
    sunk = settled_clearance(*pose)[0, checked].min()
    # The nominal stand sinks 1-2 cm on kp = 50; its calves pivot on the feet and stay clear.
    assert 0.0 < sunk < static - 5e-4
    # A dog's stance: hind feet 11 cm forward of the hips, trunk 3.5 cm lower. Every geom is
    # 12 mm up and stays so under the kinematic 2 cm sag; on the servos it tips back onto
    # its hind legs and a calf goes through the floor.
    robot = load_robot()
    feet = forward_kinematics(robot, *pose).feet.copy()
    feet[:, 2:, 0] += 0.11
    low = pose[0] - np.array([0.0, 0.0, 0.035])
    base = np.einsum("nji,nlj->nli", quat_to_matrix(pose[1]), feet - low[:, None, :])
    crouch = (low, pose[1], leg_ik(robot, base))
    assert pose_contacts(*crouch).clearance[0, checked].min() > 0.01
    low_sag, joints_sag = sagged_pose(robot, *crouch, 0.02, 0.01)
    assert pose_contacts(low_sag, pose[1], joints_sag).clearance[0, checked].min() > 0.01
    assert settled_clearance(*crouch)[0, checked].min() < -0.02


def test_servo_model_is_validated():
    with pytest.raises(ValueError, match=r"ServoModel\.kp"):
        ServoModel(kp=0.0)
    with pytest.raises(ValueError, match=r"ServoModel\.kd"):
        ServoModel(kd=-1.0)
    assert {f.name for f in fields(ServoModel)} >= {"seconds", "sample_seconds"}
    assert replace(ServoModel(), seconds=0.2).seconds == 0.2
