from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quadmimic.assets.motions.builtin import stand_clip, trot_clip
from quadmimic.assets.motions.clip import MotionClip
from quadmimic.assets.motions.quality import (
    ClipQuality,
    QualityThresholds,
    check_clip,
    check_clips,
    quality_table,
)
from quadmimic.assets.robot.ik import leg_ik
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.assets.robot.model import load_robot


def _with(clip: MotionClip, **arrays) -> MotionClip:
    return MotionClip(
        name=clip.name,
        motion_type=clip.motion_type,
        fps=clip.fps,
        root_pos=arrays.get("root_pos", clip.root_pos),
        root_quat=arrays.get("root_quat", clip.root_quat),
        joint_pos=arrays.get("joint_pos", clip.joint_pos),
    )


@pytest.fixture(scope="module")
def stand() -> MotionClip:
    return stand_clip(duration=1.0)


def test_builtin_clips_pass():
    results = check_clips([stand_clip(), trot_clip(), trot_clip(speed=1.0)])
    assert all(r.passed for r in results), quality_table(results)
    stand, trot = results[0], results[1]
    assert stand.max_penetration == pytest.approx(0.0, abs=1e-9)
    assert stand.max_foot_slip == pytest.approx(0.0, abs=1e-9)
    assert stand.peak_joint_speed == 0.0
    # Trot stance feet are planted exactly; swing feet move but are never in stance.
    assert trot.max_foot_slip < 1e-6
    assert 0.0 < trot.peak_joint_speed < 28.6
    assert 0.2 < trot.com_height_min <= trot.com_height_max < 0.4


def test_foot_pushed_one_centimetre_into_the_ground_fails(stand):
    sunk = stand.root_pos - np.array([0.0, 0.0, 0.01])
    result = check_clip(_with(stand, root_pos=sunk))
    assert not result.passed
    assert result.max_penetration == pytest.approx(0.01, abs=1e-9)
    assert any("ground penetration 10.0 mm" in f and "foot" in f for f in result.failures)
    # 4 mm stays within the default 5 mm.
    assert check_clip(_with(stand, root_pos=stand.root_pos - np.array([0.0, 0.0, 0.004]))).passed


def test_trunk_on_the_ground_counts_as_penetration(stand):
    low = stand.root_pos.copy()
    low[:, 2] = 0.05  # trunk box half height is 0.057
    result = check_clip(_with(stand, root_pos=low))
    assert result.max_penetration > 0.2  # the feet are far deeper than the trunk
    assert not result.passed


def test_stance_foot_dragged_sideways_fails_slip(stand):
    robot = load_robot()
    kin = forward_kinematics(robot, stand.root_pos, stand.root_quat, stand.joint_pos)
    feet = kin.feet.copy()
    speed = 0.3  # m/s, sideways for 0.2 s (6 cm), while the FR foot stays on the ground
    t = np.arange(stand.num_frames) / stand.fps
    feet[:, 0, 1] -= speed * np.clip(t - 0.3, 0.0, 0.2)
    base = feet - stand.root_pos[:, None, :]  # identity orientation
    result = check_clip(_with(stand, joint_pos=leg_ik(robot, base)))
    assert result.max_foot_slip == pytest.approx(speed, rel=1e-6)
    assert not result.passed
    assert any("foot slip" in f and "FR foot" in f for f in result.failures)
    relaxed = QualityThresholds(max_foot_slip=0.35)
    assert check_clip(_with(stand, joint_pos=leg_ik(robot, base)), relaxed).passed


def test_lifted_foot_moving_is_not_slip(stand):
    robot = load_robot()
    kin = forward_kinematics(robot, stand.root_pos, stand.root_quat, stand.joint_pos)
    feet = kin.feet.copy()
    feet[:, 0, 2] += 0.011  # just above the 1 cm contact margin
    feet[:, 0, 1] -= 0.5 * np.clip(np.arange(stand.num_frames) / stand.fps - 0.3, 0.0, 0.1)
    joints = leg_ik(robot, feet - stand.root_pos[:, None, :])
    assert check_clip(_with(stand, joint_pos=joints)).max_foot_slip == 0.0


def test_joint_over_its_bound_fails(stand):
    joints = stand.joint_pos.copy()
    joints[10:20, 5] = -2.2  # FL calf; the paper's bound is -2.1
    result = check_clip(_with(stand, joint_pos=joints))
    assert result.joint_bound_violation == pytest.approx(0.1)
    assert any("FL_lower_joint = -2.200" in f for f in result.failures)
    joints[10:20, 5] = -2.105  # inside the 0.01 rad tolerance
    assert check_clip(_with(stand, joint_pos=joints)).joint_bound_violation == pytest.approx(0.005)


def test_joint_speed_and_com_height_fail(stand):
    joints = stand.joint_pos.copy()
    joints[30:, 0] += 0.5  # a 0.5 rad step in one 1/60 s frame: 30 rad/s
    result = check_clip(_with(stand, joint_pos=joints))
    assert result.peak_joint_speed == pytest.approx(30.0)
    assert any("joint speed 30.0 rad/s" in f for f in result.failures)
    high = stand.root_pos + np.array([0.0, 0.0, 1.0])
    result = check_clip(_with(stand, root_pos=high))
    assert result.com_height_max > 1.2
    assert any("CoM height" in f for f in result.failures)


def test_thresholds_are_validated():
    with pytest.raises(ValueError, match="max_penetration"):
        QualityThresholds(max_penetration=-1.0)
    with pytest.raises(ValueError, match="must be a number"):
        QualityThresholds(max_foot_slip="fast")
    with pytest.raises(ValueError, match="com_height_min"):
        QualityThresholds(com_height_min=0.5, com_height_max=0.4)
    with pytest.raises(dataclasses.FrozenInstanceError):
        QualityThresholds().max_penetration = 1.0  # type: ignore[misc]


def test_table_lists_every_clip_and_every_failure(stand):
    bad = _with(stand, root_pos=stand.root_pos - np.array([0.0, 0.0, 0.02]))
    results = check_clips([stand, bad, trot_clip(duration=1.0)])
    assert [r.passed for r in results] == [True, False, True]
    assert isinstance(results[1], ClipQuality) and results[1].failures
    table = quality_table(results)
    lines = table.splitlines()
    assert lines[0].split()[:3] == ["clip", "type", "frames"]
    assert sum("FAIL" in line for line in lines) == 1
    assert "2 of 3 clips passed" in table
    assert results[1].failures[0] in table
