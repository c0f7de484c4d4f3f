"""Footholds, swing trajectories, leg IK and the generator's own validity checks.

Each stance of each foot gets one foothold on the ground: the mean over that stance of the
foot's neutral point (its nominal standing position carried along the travelled path and
heading), so the hip passes over the planted foot in mid-stance and the foot never slides.
A swing lifts the foot straight up first, moves it to the next foothold along a minimum-jerk
path while it is clear of the ground, and sets it down vertically: a foot below 1 cm never
moves sideways (skating), and the 16 s^2 (1 - s)^2 height profile starts and ends with zero
vertical speed. Joint angles come from the analytic leg IK on these targets; nothing is
filtered after IK, because smoothing joint angles would make planted feet slide.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from quadmimic.assets.motions.commands import RootTrajectory
from quadmimic.assets.motions.gaits import GaitSchedule
from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_UPPER, NOMINAL_POSE
from quadmimic.assets.robot.ik import leg_ik
from quadmimic.assets.robot.kinematics import forward_kinematics, trunk_corners
from quadmimic.assets.robot.model import RobotDescription
from quadmimic.assets.robot.rotations import quat_to_matrix

# Fraction of the swing at each end spent moving vertically only (foot lifting / lowering).
VERTICAL_PART = 0.12
# Hip-to-foot length kept for a swinging leg (calf -1.98 rad; the bound is -2.1), and the
# lowest useful swing apex (a lower foot would brush the ground while moving).
MIN_LEG_LENGTH = 0.218
MIN_SWING_HEIGHT = 0.035


def minimum_jerk(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def swing_lift(s: np.ndarray) -> np.ndarray:
    """Height profile of a swing, 0 -> 1 -> 0 on s in [0, 1], zero slope at both ends."""
    return 16.0 * s**2 * (1.0 - s) ** 2


@functools.lru_cache(maxsize=4)
def nominal_feet(robot: RobotDescription) -> np.ndarray:
    """Foot centres (4, 3) in the base frame at the nominal pose, level trunk."""
    kin = forward_kinematics(
        robot, np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0, 0.0]]), NOMINAL_POSE[None]
    )
    return kin.feet[0].copy()


def neutral_points(root: RootTrajectory, offsets: np.ndarray) -> np.ndarray:
    """World xy (T, 4, 2) of heading-frame offsets (4, 2) carried along the travelled path."""
    cos, sin = np.cos(root.yaw)[:, None], np.sin(root.yaw)[:, None]
    x = root.travel[:, None, 0] + cos * offsets[None, :, 0] - sin * offsets[None, :, 1]
    y = root.travel[:, None, 1] + sin * offsets[None, :, 0] + cos * offsets[None, :, 1]
    return np.stack([x, y], axis=-1)


def swing_amplitude(
    robot: RobotDescription, root: RootTrajectory, height: np.ndarray
) -> np.ndarray:
    """Swing apex (T, 4) per leg: the gait's ``height`` (T,), lowered where the hip is too
    low for the folded leg (calf bound -2.1 rad: a leg is never shorter than ~0.2 m)."""
    hips = robot.joint_origin[:, 0] + robot.joint_origin[:, 1]  # thigh joints, base frame
    hip_z = root.pos[:, None, 2] + np.einsum("nj,kj->nk", quat_to_matrix(root.quat)[:, 2], hips)
    room = hip_z - robot.foot_radius - MIN_LEG_LENGTH
    amplitude = np.minimum(height[:, None], room)
    return amplitude


def plan_feet(
    root: RootTrajectory, schedule: GaitSchedule, offsets: np.ndarray, robot: RobotDescription
) -> np.ndarray:
    """World foot-centre targets (T, 4, 3) for a schedule: planted in stance, swung between."""
    n = len(root.yaw)
    foot_radius = robot.foot_radius
    neutral = neutral_points(root, offsets)
    amplitude = swing_amplitude(robot, root, schedule.swing_height)
    if np.any(schedule.swing & (amplitude < MIN_SWING_HEIGHT)):
        raise ValueError("the body is too low to lift a swinging foot clear of the ground")
    feet = np.empty((n, 4, 3))
    frames = np.arange(n)
    for leg in range(4):
        swing = schedule.swing[:, leg]
        stance = ~swing
        starts = stance & ~np.concatenate([[False], stance[:-1]])
        sid = np.cumsum(starts) - 1  # stance index; in a swing, the index of the stance before
        count = int(sid.max()) + 1 if n else 0
        weights = np.bincount(sid[stance], minlength=count).astype(float)
        holds = np.stack(
            [
                np.bincount(sid[stance], neutral[stance, leg, k], minlength=count) / weights
                for k in range(2)
            ],
            axis=1,
        )
        if swing[-1]:  # the clip ends mid-swing: aim at where the next stance would centre
            last = n - 1
            rest = (1.0 - schedule.progress[last, leg]) * (1.0 - schedule.duty[last])
            ahead = (rest + 0.5 * schedule.duty[last]) / max(schedule.frequency[last], 1e-6)
            holds = np.vstack([holds, neutral[last, leg] + root.velocity[last] * ahead])
        if swing[0]:
            raise ValueError("a clip cannot start with a foot in the air")
        xy = holds[np.maximum(sid, 0)]
        z = np.full(n, foot_radius)
        if swing.any():
            s = schedule.progress[swing, leg]
            u = (s - VERTICAL_PART) / (1.0 - 2.0 * VERTICAL_PART)
            a, b = holds[sid[swing]], holds[sid[swing] + 1]
            xy[swing] = a + (b - a) * minimum_jerk(u)[:, None]
            z[swing] = foot_radius + amplitude[frames[swing], leg] * swing_lift(s)
        feet[:, leg, :2], feet[:, leg, 2] = xy, z
    return feet


def solve_joints(
    robot: RobotDescription, base_pos: np.ndarray, base_quat: np.ndarray, feet: np.ndarray
) -> np.ndarray:
    """Joint angles (T, 12) putting the foot centres at world targets ``feet`` (T, 4, 3)."""
    rot = quat_to_matrix(base_quat)
    local = np.einsum("nji,nkj->nki", rot, feet - base_pos[:, None, :])
    return leg_ik(robot, local)


@dataclass(frozen=True)
class Limits:
    """The generator's own acceptance limits, stricter than the quality check's defaults so a
    generated clip passes it with room to spare. Fixed here, not read from the quality module,
    so a dataset's bytes never depend on someone retuning the quality thresholds."""

    joint_margin: float = 0.02
    """rad inside the paper's bounds and the URDF stops: room for the policy's tracking."""
    max_joint_speed: float = 24.0
    """rad/s, under the thigh and calf motors' limit (``a1.MOTOR_SPEED_LIMIT``)."""
    ik_tolerance: float = 1e-6
    """m: a larger FK residual of the analytic IK means a target was out of reach."""
    clearance: float = 0.01
    """m: knees and trunk corners stay this far above the ground."""

    def __post_init__(self) -> None:
        if min(self.joint_margin, self.max_joint_speed, self.ik_tolerance, self.clearance) < 0:
            raise ValueError(f"Limits must be >= 0, got {self}")


def joint_bounds(robot: RobotDescription) -> tuple[np.ndarray, np.ndarray]:
    """The tighter of the paper's bounds and the URDF's hardware stops, per joint."""
    return (
        np.maximum(JOINT_LOWER, robot.urdf_joint_lower),
        np.minimum(JOINT_UPPER, robot.urdf_joint_upper),
    )


def problems(
    robot: RobotDescription,
    base_pos: np.ndarray,
    base_quat: np.ndarray,
    joints: np.ndarray,
    feet: np.ndarray,
    fps: float,
    limits: Limits = Limits(),
) -> list[str]:
    """Why a generated clip is unusable (empty list: it is fine)."""
    out = []
    kin = forward_kinematics(robot, base_pos, base_quat, joints)
    residual = float(np.abs(kin.feet - feet).max())
    if residual > limits.ik_tolerance:
        out.append(f"foot target out of reach by {residual:.4f} m")
    lower, upper = joint_bounds(robot)
    over = float(
        np.max(
            np.maximum(lower + limits.joint_margin - joints, joints - upper + limits.joint_margin)
        )
    )
    if over > 0:
        out.append(f"joint within {limits.joint_margin} rad of a bound (by {over:.3f})")
    if len(joints) > 1:
        speed = float(np.abs(np.diff(joints, axis=0)).max() * fps)
        if speed > limits.max_joint_speed:
            out.append(f"joint speed {speed:.1f} rad/s")
    if float(kin.feet[..., 2].min()) < robot.foot_radius - 1e-9:
        out.append("foot below the ground")
    knee = float(kin.joint_pos_world[:, :, 2, 2].min())
    corners = trunk_corners(kin, base_pos)
    if min(knee, float(corners[..., 2].min())) < limits.clearance:
        out.append("knee or trunk too close to the ground")
    return out
