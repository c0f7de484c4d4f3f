"""Batched lerp/slerp queries over packed clips."""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.assets.motions.builtin import stand_clip, trot_clip
from quadmimic.assets.motions.clip import MotionClip
from quadmimic.assets.robot.a1 import NOMINAL_POSE
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.assets.robot.rotations import quat_from_yaw
from quadmimic.envs.motion_library import MotionLibrary


def _turning_clip(frames: int = 31, fps: float = 30.0) -> MotionClip:
    yaw = np.linspace(0.0, 3.0, frames)
    return MotionClip(
        "turn",
        "turn_left_in_place",
        fps,
        root_pos=np.column_stack(
            [np.linspace(0, 1, frames), np.zeros(frames), np.full(frames, 0.3)]
        ),
        root_quat=quat_from_yaw(yaw),
        joint_pos=np.tile(NOMINAL_POSE, (frames, 1)),
    )


@pytest.fixture(scope="module")
def library() -> MotionLibrary:
    return MotionLibrary([stand_clip(duration=2.0), _turning_clip(), trot_clip(duration=3.0)])


def test_packing_offsets(library):
    assert library.num_frames.tolist() == [121, 31, 181]
    assert library.start.tolist() == [0, 121, 152]
    np.testing.assert_allclose(library.duration, [2.0, 1.0, 3.0])


def test_exact_at_frame_times(library):
    clip = library.clips[2]
    frames = np.arange(clip.num_frames)
    out = library.query(np.full(len(frames), 2), frames / clip.fps)
    np.testing.assert_array_equal(out.base_pos, clip.root_pos)
    np.testing.assert_array_equal(out.joint_pos, clip.joint_pos)
    np.testing.assert_allclose(out.base_quat, clip.root_quat, atol=1e-15)
    kin = forward_kinematics(library.robot, clip.root_pos, clip.root_quat, clip.joint_pos)
    np.testing.assert_allclose(out.com, kin.com, atol=1e-15)
    np.testing.assert_allclose(out.feet, kin.feet, atol=1e-15)


def test_linear_between_frames_and_slerp_stays_unit(library):
    times = np.linspace(0.0, 1.0, 301)
    out = library.query(np.ones_like(times, dtype=int), times)
    np.testing.assert_allclose(out.base_pos[:, 0], times, atol=1e-12)  # x goes 0 -> 1 m in 1 s
    np.testing.assert_allclose(np.linalg.norm(out.base_quat, axis=1), 1.0, atol=1e-12)
    yaw = 2 * np.arctan2(out.base_quat[:, 3], out.base_quat[:, 0])
    np.testing.assert_allclose(yaw, 3.0 * times, atol=1e-9)  # constant-rate slerp


def test_clamps_before_start_and_after_end(library):
    out = library.query(np.array([1, 1, 2, 2]), np.array([-5.0, 99.0, -0.01, 3.5]))
    clip1, clip2 = library.clips[1], library.clips[2]
    np.testing.assert_array_equal(out.base_pos[0], clip1.root_pos[0])
    np.testing.assert_array_equal(out.base_pos[1], clip1.root_pos[-1])
    np.testing.assert_array_equal(out.joint_pos[2], clip2.joint_pos[0])
    np.testing.assert_array_equal(out.joint_pos[3], clip2.joint_pos[-1])


def test_reference_velocities(library):
    out = library.query(np.array([1, 2]), np.array([0.5, 1.5]))
    np.testing.assert_allclose(out.base_ang_vel[0], [0.0, 0.0, 3.0], atol=1e-9)
    np.testing.assert_allclose(out.base_lin_vel[0], [1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(out.base_lin_vel[1], [0.5, 0.0, 0.0], atol=1e-9)


def test_lookup_by_name(library):
    assert library.index("turn") == 1
    with pytest.raises(KeyError, match="no clip named 'nope'"):
        library.index("nope")
