"""Clip feasibility: non-foot geoms against the floor (at the reference and under sag) and
self-collision, measured in the simulator's own MuJoCo geometry."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from quadmimic.assets.motions.builtin import stand_clip
from quadmimic.assets.motions.feasibility import collision_model, feasibility, sagged_pose
from quadmimic.assets.motions.importers import import_motion
from quadmimic.assets.motions.quality import QualityThresholds, check_clip, quality_table
from quadmimic.assets.motions.retarget import RetargetConfig
from quadmimic.assets.motions.retarget_separation import separate_feet
from quadmimic.assets.motions.settle import pair_settled_clearance
from quadmimic.assets.robot.ik import leg_ik
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.assets.robot.model import load_robot
from quadmimic.assets.robot.rotations import quat_to_matrix
from quadmimic.envs.backends.mujoco_model import MujocoModelSpec, build_model

SAG = QualityThresholds().sag_margin
MARGIN = QualityThresholds().contact_margin


def _calf_box_bottom(clip, leg: int) -> float:
    """Lowest corner of a calf's collision box, from the clip's own kinematics: the box runs
    from the knee to the foot centre (0.2 m), 0.016 m square, aligned with the calf; its
    sides are taken square to the trunk's y axis, which ignores the hip's small roll (under
    0.1 mm of height here)."""
    robot = load_robot()
    kin = forward_kinematics(robot, clip.root_pos[:1], clip.root_quat[:1], clip.joint_pos[:1])
    knee, foot = kin.joint_pos_world[0, leg, 2], kin.feet[0, leg]
    axis = (foot - knee) / np.linalg.norm(foot - knee)
    rot = quat_to_matrix(clip.root_quat[:1])[0]
    side = rot[:, 1] - axis * (rot[:, 1] @ axis)  # the calf rotates about the trunk's y
    side /= np.linalg.norm(side)
    third = np.cross(axis, side)
    centre = 0.5 * (knee + foot)
    corners = [
        centre + a * 0.1 * axis + b * 0.008 * side + c * 0.008 * third
        for a in (-1, 1)
        for b in (-1, 1)
        for c in (-1, 1)
    ]
    return min(float(p[2]) for p in corners)


def _lowered(clip, dz: float):
    return replace(clip, root_pos=clip.root_pos - np.array([0.0, 0.0, dz]))


def test_the_check_sees_the_simulators_geoms():
    check = collision_model().model
    sim = build_model(MujocoModelSpec(0.002, 0.8, 50.0, 2.0))
    assert check.ngeom == sim.ngeom
    np.testing.assert_array_equal(check.geom_type, sim.geom_type)
    np.testing.assert_array_equal(check.geom_size, sim.geom_size)
    np.testing.assert_array_equal(check.geom_bodyid, sim.geom_bodyid)
    labels = collision_model().labels
    assert "RR_lower box" in labels and "FR_foot" in labels and "trunk box 1" in labels


def test_the_clearance_is_the_calf_box_s_lowest_corner():
    stand = stand_clip(duration=0.2)
    result = feasibility(stand.root_pos, stand.root_quat, stand.joint_pos, SAG, MARGIN)
    leg = ("FR", "FL", "RR", "RL").index(result.clearance_geom[:2])
    assert result.clearance_geom.endswith("lower box")
    assert result.clearance == pytest.approx(_calf_box_bottom(stand, leg), abs=1e-4)


def test_a_calf_on_the_floor_is_flagged_and_one_2cm_above_passes():
    stand = stand_clip(duration=0.2)
    leg = 2  # RR
    on_floor = _lowered(stand, _calf_box_bottom(stand, leg))
    assert abs(_calf_box_bottom(on_floor, leg)) < 1e-9
    limits = QualityThresholds(max_penetration=1.0)  # the feet sink too: judge the calves only
    flagged = check_clip(on_floor, limits)
    assert not flagged.passed and flagged.sag_clearance < 0
    assert any("into the floor" in f and "sag margin" in f for f in flagged.failures)
    assert not flagged.kinematic_failures  # infeasible, not malformed: training is not refused
    above = _lowered(on_floor, -0.02)
    passed = check_clip(above, limits)
    assert passed.passed, passed.failures
    assert passed.clearance == pytest.approx(0.02, abs=1e-4)


def test_sag_holds_stance_feet_and_lowers_the_trunk():
    stand = stand_clip(duration=0.2)
    robot = load_robot()
    low, joints = sagged_pose(robot, stand.root_pos, stand.root_quat, stand.joint_pos, SAG, MARGIN)
    np.testing.assert_allclose(low[:, 2], stand.root_pos[:, 2] - SAG)
    before = forward_kinematics(robot, stand.root_pos, stand.root_quat, stand.joint_pos).feet
    after = forward_kinematics(robot, low, stand.root_quat, joints).feet
    np.testing.assert_allclose(after, before, atol=1e-6)  # the feet stay where they stand


def test_crossed_front_legs_are_a_self_collision():
    stand = stand_clip(duration=0.2)
    robot = load_robot()
    kin = forward_kinematics(robot, stand.root_pos, stand.root_quat, stand.joint_pos)
    feet = kin.feet.copy()
    feet[:, 0] = feet[:, 1] + np.array([0.0, -0.01, 0.0])  # FR foot next to the FL foot
    rot = quat_to_matrix(stand.root_quat)
    base = np.einsum("nji,nlj->nli", rot, feet - stand.root_pos[:, None, :])
    crossed = replace(stand, joint_pos=leg_ik(robot, base))
    result = check_clip(crossed, QualityThresholds(joint_bound_tolerance=10.0))
    assert result.self_collision_frames == crossed.num_frames
    assert "FR" in result.self_collision_pair and "FL" in result.self_collision_pair
    assert any(f.startswith("self-collision") for f in result.failures)
    assert "self" in quality_table([result])


def test_feasibility_can_be_switched_off():
    stand = stand_clip(duration=0.2)
    result = check_clip(stand, QualityThresholds(check_feasibility=False))
    assert result.passed and np.isnan(result.clearance)
    with pytest.raises(ValueError, match="check_feasibility"):
        QualityThresholds(check_feasibility=1)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["dog_walk00", "dog_run00", "dog_turn00"])
def test_standing_starts_of_real_captures_are_flagged_then_retargeted_clear(name, shared_motions):
    """The first 1.5 s of each: the dog stands with its hind calves almost flat; 1 cm of PD sag
    put them on the floor (importer version 2). The lift keeps them clear, the held stance
    settles clear, the speed limit holds, and the frames it changed are counted."""
    path = shared_motions / "dog_keypoints" / f"{name}_joint_pos.txt"
    old = import_motion(path, name=name, trim=(0, 90), config=RetargetConfig(geom_clearance=-1.0))
    before = check_clip(old)
    assert before.sag_clearance < 0 and before.sag_geom[3:] in ("lower box", "upper box")
    assert not before.passed and old.info["clearance_adjusted_frames"] == 0
    new = import_motion(path, name=name, trim=(0, 90))
    after = check_clip(new)
    assert after.passed, after.failures
    assert after.sag_clearance >= 0 and after.peak_joint_speed <= 24.0
    assert 0 < new.info["clearance_adjusted_frames"] <= new.num_frames
    # On the servos (kp = 50) its held stance sinks 3.5-4.5 cm and tips back over the dog's
    # tucked hind feet; moved and lifted, it settles clear (the frames are counted).
    assert 0 < new.info["settle_adjusted_frames"] <= new.num_frames
    settled = pair_settled_clearance(new.root_pos[:1], new.root_quat[:1], new.joint_pos[:1])
    assert settled.min() >= 0.0


def test_a_swing_foot_crossing_under_the_other_leg_moves_out_and_stance_feet_stay():
    """Front pair: FR swings across under the planted FL (as a turning dog's do). Its target
    moves out to the right by what the gap lacks, smoothly in time; FL and every contact
    frame keep their targets."""
    frames, fps = 30, 60.0
    pos = np.zeros((frames, 3))
    side = np.tile([0.0, 1.0, 0.0], (frames, 1))  # heading +x: left is +y
    raw = np.zeros((frames, 4, 3))
    raw[..., 1] = np.array([-0.13, 0.13, -0.13, 0.13])
    raw[5:25, 0, 1] = 0.13 - 0.02  # FR 2 cm right of FL: 4 cm short of the 6 cm gap
    contacts = np.ones((frames, 4), dtype=bool)
    contacts[3:27, 0] = False  # FR swings
    out, shift = separate_feet(raw, contacts, pos, side, fps, across=0.06, along=0.06)
    np.testing.assert_array_equal(out[:, 1:], raw[:, 1:])
    np.testing.assert_array_equal(out[contacts[:, 0], 0], raw[contacts[:, 0], 0])
    gap = out[5:25, 1, 1] - out[5:25, 0, 1]
    assert gap[3:-3].min() >= 0.06 - 1e-9  # the full gap once the lift-off ramp is past
    assert (shift[:, 1:] == 0).all() and shift[:, 0].max() > 0.04 - 1e-9
    assert np.abs(np.diff(shift[:, 0])).max() < 0.03  # no jump: a smooth bend
    apart = raw.copy()
    apart[:, 0, 1] = -0.2
    same, none = separate_feet(apart, contacts, pos, side, fps, across=0.06, along=0.06)
    assert (none == 0).all() and same is apart
