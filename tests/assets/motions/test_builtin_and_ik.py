from __future__ import annotations

import numpy as np

from quadmimic.assets.motions.builtin import stand_clip, trot_clip
from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_UPPER, NOMINAL_POSE
from quadmimic.assets.robot.ik import leg_ik
from quadmimic.assets.robot.kinematics import forward_kinematics, standing_height
from quadmimic.assets.robot.model import load_robot


def test_ik_inverts_fk_over_the_joint_bounds():
    robot = load_robot()
    q = np.random.default_rng(0).uniform(JOINT_LOWER, JOINT_UPPER, size=(500, 12))
    kin = forward_kinematics(robot, np.zeros((500, 3)), np.tile([1.0, 0, 0, 0], (500, 1)), q)
    np.testing.assert_allclose(leg_ik(robot, kin.feet), q, atol=1e-9)


def test_stand_clip_rests_on_its_feet():
    clip = stand_clip()
    robot = load_robot()
    kin = forward_kinematics(robot, clip.root_pos[:1], clip.root_quat[:1], clip.joint_pos[:1])
    np.testing.assert_allclose(kin.feet[0, :, 2], robot.foot_radius, atol=1e-12)
    assert clip.root_pos[0, 2] == standing_height()
    np.testing.assert_array_equal(clip.joint_pos[0], NOMINAL_POSE)


def test_trot_moves_diagonal_feet_together_at_the_commanded_speed():
    clip = trot_clip(speed=0.5)
    robot = load_robot()
    kin = forward_kinematics(robot, clip.root_pos, clip.root_quat, clip.joint_pos)
    lifted = kin.feet[:, :, 2] > robot.foot_radius + 1e-6  # FR, FL, RR, RL
    np.testing.assert_array_equal(lifted[:, 0], lifted[:, 3])  # FR with RL
    np.testing.assert_array_equal(lifted[:, 1], lifted[:, 2])  # FL with RR
    assert not np.any(lifted[:, 0] & lifted[:, 1])
    assert np.all(clip.joint_pos >= JOINT_LOWER) and np.all(clip.joint_pos <= JOINT_UPPER)
    speed = (clip.root_pos[-1, 0] - clip.root_pos[0, 0]) / clip.duration
    assert abs(speed - 0.5) < 1e-9
    # Planted feet do not slide: stance-foot horizontal speed is zero.
    planted = ~lifted[1:] & ~lifted[:-1]
    slip = np.linalg.norm(np.diff(kin.feet[:, :, :2], axis=0), axis=-1)[planted]
    assert slip.max() < 1e-9
