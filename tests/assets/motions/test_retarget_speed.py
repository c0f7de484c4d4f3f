"""Out-of-reach source feet: the retargeted clip stays under the joint-speed bound."""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.assets.motions.quality import QualityThresholds, check_clip
from quadmimic.assets.motions.retarget import Keypoints, RetargetConfig, retarget_keypoints
from quadmimic.assets.motions.retarget_speed import limit_joint_speed

FPS = 60.0


def _stretching_trot(rise: float, frames: int = 240) -> Keypoints:
    """A 0.5 m/s trot (hips 0.28 m up, each foot planted half of a 0.5 s cycle) whose hips
    rise by ``rise`` m for ~0.2 s around t = 2 s over planted feet: a dog stretching up on
    legs longer than the A1's (its reach at the calf bound is ~0.39 m)."""
    t = np.arange(frames) / FPS
    x = np.array([0.183, 0.183, -0.183, -0.183])
    hips = np.zeros((frames, 4, 3))
    hips[..., 0] = x + 0.5 * t[:, None]
    hips[..., 1] = np.array([-0.047, 0.047, -0.047, 0.047])
    hips[..., 2] = 0.28 + rise * np.exp(-0.5 * ((t - 2.0) / 0.1) ** 2)[:, None]
    toes = hips.copy()
    for leg in range(4):
        phase = (2.0 * t + (0.5 if leg in (1, 2) else 0.0)) % 1.0
        stance = phase < 0.5
        toes[:, leg, 0] = (
            x[leg] + 0.5 * t - 0.125 + 0.25 * np.where(stance, 0.5 - phase, 2 * phase - 1.5)
        )
        toes[:, leg, 2] = 0.02 + np.where(stance, 0.0, 0.06 * np.sin(2 * np.pi * (phase - 0.5)))
    return Keypoints(hips, toes, FPS)


@pytest.mark.parametrize("rise", [0.25, 0.3])
def test_an_out_of_reach_stretch_stays_under_the_joint_speed_bound(rise):
    keypoints = _stretching_trot(rise)
    # Without the limit the IK jumps off the calf bound in one frame (0.3 m: 64 rad/s).
    unlimited = RetargetConfig(scale=1.0, max_joint_speed=1e6)
    raw = retarget_keypoints(keypoints, "stretch", config=unlimited).clip
    assert check_clip(raw).peak_joint_speed > QualityThresholds().max_joint_speed
    assert raw.info["reach_adjusted_frames"] == 0
    clip = retarget_keypoints(keypoints, "stretch", config=RetargetConfig(scale=1.0)).clip
    quality = check_clip(clip)
    assert quality.passed, quality.failures
    assert quality.peak_joint_speed <= 24.0 + 1e-9
    adjusted = clip.info["reach_adjusted_frames"]
    assert 0 < adjusted < 20  # a few frames around the stretch, reported, not the whole clip
    # The repair is local: away from the stretch the two clips are the same.
    far = np.r_[0:90, 150:240]
    np.testing.assert_allclose(clip.joint_pos[far], raw.joint_pos[far], atol=1e-9)


def test_a_reachable_trot_is_left_alone():
    clip = retarget_keypoints(_stretching_trot(0.0), "trot", config=RetargetConfig(scale=1.0)).clip
    assert clip.info["reach_adjusted_frames"] == 0 and check_clip(clip).passed


def test_limit_joint_speed_blends_a_step_over_the_fewest_frames():
    joints = np.zeros((61, 12))
    joints[30:, 2] = -0.5  # a calf jumps 0.5 rad in one frame: 30 rad/s
    joints[:, 5] = np.linspace(0.0, 0.3, 61)  # a slow joint of another leg: untouched
    out, changed = limit_joint_speed(joints, FPS, max_speed=24.0)
    steps = np.abs(np.diff(out, axis=0)) * FPS
    assert steps.max() <= 24.0 + 1e-9
    # Smoothstep peak <= 1.5 x the mean step: 0.5 rad over 3 steps (frames 28 to 31) is at
    # most 0.25 rad per frame, 15 rad/s; so only frames 29 and 30 change.
    assert changed == 2 and steps[:, 2].max() <= 15.0
    np.testing.assert_array_equal(out[:29], joints[:29])
    np.testing.assert_array_equal(out[31:], joints[31:])
    np.testing.assert_array_equal(out[:, 5], joints[:, 5])
    assert np.all(np.diff(out[:, 2]) <= 0)  # monotone: no overshoot
    same, none = limit_joint_speed(out, FPS, max_speed=24.0)
    assert none == 0 and np.array_equal(same, out)
