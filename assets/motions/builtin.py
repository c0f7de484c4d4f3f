"""Small built-in clips (stand, trot) made from the robot model, for tests and benchmarks.

The named datasets come from the generator (:mod:`quadmimic.assets.motions.generator`); these
two need no build and are enough to exercise the task and to benchmark learning on one trot.
"""

from __future__ import annotations

import numpy as np

from quadmimic.assets.motions.clip import MotionClip
from quadmimic.assets.robot.a1 import NOMINAL_POSE
from quadmimic.assets.robot.ik import leg_ik
from quadmimic.assets.robot.kinematics import IDENTITY_QUAT, forward_kinematics, standing_height
from quadmimic.assets.robot.model import load_robot


def stand_clip(duration: float = 10.0, fps: float = 60.0) -> MotionClip:
    """The nominal pose, standing still."""
    frames = round(duration * fps) + 1
    height = standing_height()
    return MotionClip(
        name="stand",
        motion_type="stand",
        fps=fps,
        root_pos=np.tile([0.0, 0.0, height], (frames, 1)),
        root_quat=np.tile(IDENTITY_QUAT, (frames, 1)),
        joint_pos=np.tile(NOMINAL_POSE, (frames, 1)),
        info={"generator": "builtin.stand_clip"},
    )


def trot_clip(
    speed: float = 0.5,
    duration: float = 10.0,
    fps: float = 60.0,
    period: float = 0.4,
    duty: float = 0.5,
    swing_height: float = 0.06,
    body_height: float = 0.30,
) -> MotionClip:
    """A straight trot: diagonal pairs (FR+RL, FL+RR) in antiphase, feet planted in stance."""
    robot = load_robot()
    t = np.arange(round(duration * fps) + 1) / fps
    body_x = speed * t
    nominal = forward_kinematics(robot, np.zeros((1, 3)), IDENTITY_QUAT[None], NOMINAL_POSE[None])
    neutral = nominal.feet[0, :, :2]
    leg_phase = np.array([0.0, 0.5, 0.5, 0.0])  # FR, FL, RR, RL
    phase = (t[:, None] / period + leg_phase[None]) % 1.0
    # Mid-stance time of the current (stance) or last (swing) stance phase of each foot.
    since_mid = (phase - duty / 2.0) * period
    mid = t[:, None] - since_mid
    in_swing = phase >= duty
    swing = np.clip((phase - duty) / (1.0 - duty), 0.0, 1.0)
    blend = np.where(in_swing, swing**2 * (3.0 - 2.0 * swing), 0.0)
    x_last = speed * mid
    x_next = speed * (mid + period)
    feet = np.zeros((len(t), 4, 3))
    feet[..., 0] = x_last + (x_next - x_last) * blend + neutral[None, :, 0]
    feet[..., 1] = neutral[None, :, 1]
    feet[..., 2] = robot.foot_radius + np.where(in_swing, swing_height * np.sin(np.pi * swing), 0.0)
    base = np.stack([body_x, np.zeros_like(t), np.full_like(t, body_height)], axis=1)
    joint_pos = leg_ik(robot, feet - base[:, None, :])
    return MotionClip(
        name=f"trot_{speed:g}mps",
        motion_type="trot",
        fps=fps,
        root_pos=base,
        root_quat=np.tile(IDENTITY_QUAT, (len(t), 1)),
        joint_pos=joint_pos,
        info={"generator": "builtin.trot_clip", "speed": speed, "period": period, "duty": duty},
    )
