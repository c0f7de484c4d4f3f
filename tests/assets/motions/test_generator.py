"""The command-driven generator: commands, root integration, gait schedules, feet, clips."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadmimic.assets.motions.commands import (
    CommandError,
    CommandEvent,
    CommandKey,
    CommandSequence,
    box_ramp,
    gaussian_smooth,
    integrate_root,
    interpolate,
)
from quadmimic.assets.motions.footsteps import (
    VERTICAL_PART,
    nominal_feet,
    plan_feet,
    problems,
    solve_joints,
)
from quadmimic.assets.motions.gaits import (
    GAITS,
    GRAVITY,
    GaitError,
    JumpTiming,
    SegmentParams,
    jump_profile,
    plan_schedule,
    rest_phase,
)
from quadmimic.assets.motions.generator import GENERATED_TYPES, generate_clip
from quadmimic.assets.motions.quality import check_clip, quality_table
from quadmimic.assets.robot.model import load_robot

FPS = 60.0


def test_every_table_one_type_has_a_generator():
    assert set(GENERATED_TYPES) == {
        "stand", "step", "pace", "trot", "gallop", "jump", "turn_left", "turn_right", "sit",
        "lie", "turn_left_in_place", "turn_right_in_place", "triangle", "star", "random_mixed",
    }  # fmt: skip


def test_ramp_and_smoothing_keep_the_integral_so_turns_are_exact():
    held = np.zeros(400)
    held[50:170] = 1.5  # a key held for 2 s at 60 Hz
    ramped = box_ramp(held, 36)
    # A linear ramp of 36 frames starting at the key press.
    np.testing.assert_allclose(ramped[50:86], np.arange(1, 37) / 36 * 1.5)
    smooth = gaussian_smooth(ramped, 4.8)
    assert smooth.sum() == pytest.approx(held.sum(), rel=1e-12)
    seq = CommandSequence(
        (CommandKey(0.0), CommandKey(1.0, "trot", yaw_rate=1.2), CommandKey(3.5, "trot")),
        duration=6.0,
    )
    cmd = interpolate(seq)
    root = integrate_root(cmd, 0.3)
    assert root.yaw[-1] == pytest.approx(1.2 * 2.5, abs=1e-9)  # held 2.5 s
    assert cmd.yaw_rate[: round(1.0 * FPS)].max() == 0.0  # nothing before the key press


def test_root_integrates_heading_frame_velocity():
    seq = CommandSequence(
        (CommandKey(0.0, "trot", forward=0.5, lateral=0.2),), duration=4.0, ramp_time=0.0,
        smooth_sigma=0.0,
    )  # fmt: skip
    root = integrate_root(interpolate(seq), 0.3, start_yaw=math.pi / 2)
    # Heading +y: forward is +y, lateral (left) is -x.
    np.testing.assert_allclose(root.travel[-1], [-0.2 * 4.0, 0.5 * 4.0], atol=1e-12)
    np.testing.assert_allclose(root.pos[:, 2], 0.3)


def test_command_validation():
    with pytest.raises(CommandError, match="first key"):
        CommandSequence((CommandKey(1.0),), duration=2.0)
    with pytest.raises(CommandError, match="increase"):
        CommandSequence((CommandKey(0.0), CommandKey(2.0), CommandKey(1.0)), duration=3.0)
    with pytest.raises(CommandError, match="stand"):
        CommandKey(0.0, "stand", forward=0.3)
    with pytest.raises(CommandError, match="unknown kind"):
        CommandEvent("dance", 0.0)
    with pytest.raises(CommandError, match="finite"):
        CommandKey(0.0, "trot", forward=float("nan"))


def test_rest_phases():
    trot = GAITS["trot"]
    phase = rest_phase(np.array(trot.touchdown), trot.duty)
    legs = (phase - np.array(trot.touchdown)) % 1.0
    assert np.all(legs < trot.duty)  # all four feet down
    assert rest_phase(np.array(GAITS["gallop"].touchdown), GAITS["gallop"].duty) is None


def _schedule(keys, duration=6.0, params=None):
    seq = CommandSequence(tuple(keys), duration)
    cmd = interpolate(seq)
    speed = np.hypot(cmd.forward, cmd.lateral) + np.abs(cmd.yaw_rate) * 0.23
    params = params or [SegmentParams(0.4, 0.07)]
    return seq, cmd, plan_schedule(cmd.gait, speed, FPS, cmd.settle_time, params)


def test_a_stop_ends_with_all_feet_down_and_feet_planted():
    keys = [CommandKey(0.0), CommandKey(0.5, "trot", forward=0.8), CommandKey(3.5)]
    _, cmd, sched = _schedule(keys)
    stopped = round((3.5 + cmd.settle_time) * FPS) + 2
    assert not sched.swing[stopped:].any()
    assert not sched.swing[: round(0.5 * FPS)].any()
    robot = load_robot()
    root = integrate_root(cmd, 0.3)
    feet = plan_feet(root, sched, nominal_feet(robot)[:, :2], robot)
    # The body stops over its feet: after stopping, the feet sit under the hips (within 6 cm).
    hips = root.travel[-1] + nominal_feet(robot)[:, :2]
    assert np.abs(feet[-1, :, :2] - hips).max() < 0.06
    # Planted feet never move; lifted feet are in the air.
    stance = ~sched.swing
    moved = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1)
    assert moved[stance[1:] & stance[:-1]].max() < 1e-12
    assert np.all(feet[sched.swing][:, 2] > robot.foot_radius)
    # While a foot is low (first / last VERTICAL_PART of the swing) it only moves vertically.
    low = sched.swing & ((sched.progress < VERTICAL_PART) | (sched.progress > 1.0 - VERTICAL_PART))
    assert low.any()
    swing_xy = np.where(low[..., None], feet[..., :2], np.nan)
    for leg in range(4):
        for start, end in _runs(sched.swing[:, leg]):
            a = feet[start - 1, leg, :2]
            head = swing_xy[start:end, leg][~np.isnan(swing_xy[start:end, leg, 0])]
            assert np.all(
                (np.abs(head - a).max(axis=1) < 1e-12)
                | (np.abs(head - feet[end, leg, :2]).max(axis=1) < 1e-12)
            )


def _runs(mask):
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [(a, b) for a, b in edges.reshape(-1, 2) if a > 0 and b < len(mask)]


def test_stride_frequency_keeps_up_with_speed():
    keys = [CommandKey(0.0), CommandKey(0.3, "trot", forward=1.2)]
    _, cmd, sched = _schedule(keys, params=[SegmentParams(0.45, 0.07)])
    fast = cmd.forward > 1.19
    # Stance travel v * duty / f stays within the gait's max_stride.
    travel = cmd.forward[fast] * sched.duty[fast] / sched.frequency[fast]
    assert travel.max() <= GAITS["trot"].max_stride + 1e-9
    assert sched.duty[fast].max() == pytest.approx(GAITS["trot"].fast_duty, abs=1e-3)


def test_gallop_cannot_stop_directly():
    keys = [CommandKey(0.0), CommandKey(0.3, "trot", forward=1.0),
            CommandKey(1.5, "gallop", forward=1.5), CommandKey(3.5)]  # fmt: skip
    with pytest.raises(GaitError, match="all feet down"):
        _schedule(keys, params=[SegmentParams(0.4, 0.07), SegmentParams(0.33, 0.07)])


def test_jump_profile_is_continuous_and_ballistic_in_flight():
    timing = JumpTiming(crouch=24, push=9, flight=16, land=7, recover=24, rest=6, fps=FPS)
    prof = jump_profile(timing, z_rest=0.28, z_takeoff=0.31)
    z = prof["z"]
    assert len(z) == timing.frames
    vz = np.diff(z) * FPS
    assert np.abs(np.diff(vz)).max() * FPS < 3.0 * GRAVITY  # no velocity jumps
    flight = prof["flight"]
    t = np.flatnonzero(flight) / FPS
    acc = 2.0 * np.polyfit(t, z[flight], 2)[0]
    assert acc == pytest.approx(-GRAVITY, rel=1e-9)
    apex = timing.takeoff_speed**2 / (2 * GRAVITY)
    assert z[flight].max() - 0.31 == pytest.approx(apex, abs=1e-3)
    assert z[-1] == pytest.approx(0.28)


@pytest.fixture(scope="module")
def short_clips():
    """One clip of every type (4 s; the traces need 8 s), drawn from seed 3."""
    return {
        kind: generate_clip(
            kind, np.random.default_rng(3), duration=8.0 if kind in ("star", "triangle") else 4.0
        )
        for kind in GENERATED_TYPES
    }


def test_every_type_passes_the_quality_check(short_clips):
    results = [check_clip(clip) for clip in short_clips.values()]
    assert all(r.passed for r in results), quality_table(results)
    for r in results:
        assert r.max_penetration < 1e-3  # foot centres stay >= the 2 cm foot radius
        assert r.max_foot_slip < 0.02
        assert r.joint_bound_violation == 0.0
        assert r.peak_joint_speed < 24.0
        assert r.com_height_min > 0.15 and r.com_height_max < 0.6


def test_generator_limits_catch_a_bad_clip(short_clips):
    clip = short_clips["trot"]
    robot = load_robot()
    from quadmimic.assets.robot.kinematics import forward_kinematics

    feet = forward_kinematics(robot, clip.root_pos, clip.root_quat, clip.joint_pos).feet
    assert problems(robot, clip.root_pos, clip.root_quat, clip.joint_pos, feet, FPS) == []
    low = clip.root_pos - [0.0, 0.0, 0.1]  # trunk sunk 10 cm: feet targets underground
    joints = solve_joints(robot, low, clip.root_quat, feet)
    found = problems(robot, low, clip.root_quat, joints, feet, FPS)
    assert any("joint" in p for p in found)


def test_same_seed_same_clip_other_seed_other_clip():
    a = generate_clip("random_mixed", np.random.default_rng(11), duration=5.0)
    b = generate_clip("random_mixed", np.random.default_rng(11), duration=5.0)
    c = generate_clip("random_mixed", np.random.default_rng(12), duration=5.0)
    np.testing.assert_array_equal(a.joint_pos, b.joint_pos)
    np.testing.assert_array_equal(a.root_pos, b.root_pos)
    assert a.info == b.info
    assert not np.array_equal(a.root_pos, c.root_pos)


def test_clip_length_and_metadata(short_clips):
    clip = short_clips["pace"]
    assert clip.num_frames == 241 and clip.fps == FPS and clip.duration == 4.0
    assert clip.info["generator_version"] >= 1 and clip.info["gaits"] == ["pace"]


def test_bad_requests_are_clear_errors():
    with pytest.raises(ValueError, match="no generator for motion type 'dance'"):
        generate_clip("dance", np.random.default_rng(0))
    with pytest.raises(ValueError, match="5-sided trace needs more than 4 s"):
        generate_clip("star", np.random.default_rng(0), duration=4.0)
