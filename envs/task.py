"""The imitation task of the paper (Sec. III-B), vectorised over N envs.

Observation (paper: 42 + 24 x 8 = 234), in this order:

=========  =====  ===================================================================
slice      size   content
=========  =====  ===================================================================
com        3      robot CoM, origin (world) frame
base_rot   9      base rotation matrix, row-major
joint_pos  12     joint angles (FR, FL, RR, RL x hip, thigh, calf)
com_vel    3      CoM linear velocity, world frame
gyro       3      base angular velocity in the base frame (what the IMU gyro reads)
joint_vel  12     joint velocities
ref[k]     24     for each reference offset k: joint angles 12, rotation matrix 9, CoM 3
=========  =====  ===================================================================

Reward terms (each reported under ``reward/<term>``):
``com = w1 exp(-k1 |x̄-x|²)``, ``orientation = w2 exp(-k2 |R̄-R|²_F)``,
``feet = w3 exp(-k3 Σ_feet |ē-e|²)``. Their sum is at most w1 + w2 + w3 = 1.35.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadmimic.envs.backends.base import SimState
from quadmimic.envs.config import RewardConfig
from quadmimic.envs.kinematics import Kinematics, com_velocity, forward_kinematics
from quadmimic.envs.motion.library import MotionLibrary, MotionState
from quadmimic.envs.robot import RobotDescription

ROBOT_FIELDS = (
    ("com", 3),
    ("base_rot", 9),
    ("joint_pos", 12),
    ("com_vel", 3),
    ("gyro", 3),
    ("joint_vel", 12),
)
REFERENCE_FIELDS = (("joint_pos", 12), ("base_rot", 9), ("com", 3))
REWARD_TERMS = ("com", "orientation", "feet")


@dataclass(frozen=True)
class ObservationLayout:
    """Named slices of the observation vector for a given set of reference offsets."""

    reference_offsets: tuple[float, ...]

    @property
    def robot_size(self) -> int:
        return sum(size for _, size in ROBOT_FIELDS)

    @property
    def reference_size(self) -> int:
        return sum(size for _, size in REFERENCE_FIELDS)

    @property
    def size(self) -> int:
        return self.robot_size + self.reference_size * len(self.reference_offsets)

    def slices(self) -> dict[str, slice]:
        """``{"com": slice(0, 3), ..., "ref[0].joint_pos": slice(42, 54), ...}``."""
        out, start = {}, 0
        for name, size in ROBOT_FIELDS:
            out[name] = slice(start, start + size)
            start += size
        for k in range(len(self.reference_offsets)):
            for name, size in REFERENCE_FIELDS:
                out[f"ref[{k}].{name}"] = slice(start, start + size)
                start += size
        return out


@dataclass(frozen=True, eq=False)
class RobotFeatures:
    """Task-space quantities of the simulated robots, computed from the generalized state."""

    kin: Kinematics
    com_vel: np.ndarray
    gyro: np.ndarray


def robot_features(robot: RobotDescription, state: SimState) -> RobotFeatures:
    kin = forward_kinematics(robot, state.base_pos, state.base_quat, state.joint_pos)
    com_vel = com_velocity(
        robot, kin, state.base_pos, state.base_lin_vel, state.base_ang_vel, state.joint_vel
    )
    gyro = np.einsum("nji,nj->ni", kin.base_rot, state.base_ang_vel)
    return RobotFeatures(kin, com_vel, gyro)


def query_window(
    motions: MotionLibrary, clip_ids: np.ndarray, times: np.ndarray, offsets: tuple[float, ...]
) -> tuple[MotionState, MotionState]:
    """Reference now and at ``times + offsets`` with one library query.

    Returns (current (N,), window (N * len(offsets),) ordered env-major).
    """
    n, k = len(clip_ids), len(offsets)
    query_times = np.concatenate([times, (times[:, None] + np.asarray(offsets)).ravel()])
    query_clips = np.concatenate([clip_ids, np.repeat(clip_ids, k)])
    ref = motions.query(query_clips, query_times)
    fields = ref.__dataclass_fields__
    current = MotionState(*(getattr(ref, f)[:n] for f in fields))
    window = MotionState(*(getattr(ref, f)[n:] for f in fields))
    return current, window


def heading_rotation(base_rot: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation about z by the yaw of each base rotation (its heading frame)."""
    yaw = np.arctan2(base_rot[:, 1, 0], base_rot[:, 0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros((len(yaw), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -s, s, c
    out[:, 2, 2] = 1.0
    return out


def observation(
    state: SimState,
    features: RobotFeatures,
    window: MotionState,
    frame: str = "world",
) -> np.ndarray:
    """(N, layout.size) float32 observation; ``window`` as returned by :func:`query_window`.

    ``frame="heading"`` keeps the layout and expresses its positions, rotations and the CoM
    velocity in the robot's heading frame (see ``TaskConfig.observation_frame``).
    """
    n = state.base_pos.shape[0]
    com, base_rot, com_vel = features.kin.com, features.kin.base_rot, features.com_vel
    ref_rot, ref_com = window.base_rot, window.com
    if frame == "heading":
        k = len(ref_com) // n
        to_heading = np.swapaxes(heading_rotation(base_rot), 1, 2)  # world -> heading
        per_ref = np.repeat(to_heading, k, axis=0)
        ref_rot = per_ref @ ref_rot
        ref_com = np.einsum("nij,nj->ni", per_ref, ref_com - np.repeat(com, k, axis=0))
        base_rot = to_heading @ base_rot
        com_vel = np.einsum("nij,nj->ni", to_heading, com_vel)
        com = np.stack([np.zeros(n), np.zeros(n), com[:, 2]], axis=1)
    reference = np.concatenate([window.joint_pos, ref_rot.reshape(-1, 9), ref_com], axis=1).reshape(
        n, -1
    )
    robot_part = np.concatenate(
        [com, base_rot.reshape(n, 9), state.joint_pos, com_vel, features.gyro, state.joint_vel],
        axis=1,
    )
    return np.concatenate([robot_part, reference], axis=1).astype(np.float32)


def reward_terms(
    config: RewardConfig, features: RobotFeatures, ref: MotionState
) -> dict[str, np.ndarray]:
    """Weighted reward terms (N,) each; their sum is the reward."""
    kin = features.kin
    com_err = np.sum((ref.com - kin.com) ** 2, axis=1)
    rot_err = np.sum((ref.base_rot - kin.base_rot) ** 2, axis=(1, 2))
    feet_err = np.sum((ref.feet - kin.feet) ** 2, axis=(1, 2))
    return {
        "com": config.com_weight * np.exp(-config.com_sensitivity * com_err),
        "orientation": config.orientation_weight
        * np.exp(-config.orientation_sensitivity * rot_err),
        "feet": config.feet_weight * np.exp(-config.feet_sensitivity * feet_err),
    }


def tracking_errors(features: RobotFeatures, ref: MotionState) -> dict[str, np.ndarray]:
    """Unweighted tracking errors (N,) each, in physical units, for evaluation.

    ``com``: CoM distance (m); ``orientation``: geodesic angle between the base rotations
    (rad); ``feet``: mean foot distance over the four feet (m).
    """
    kin = features.kin
    relative = np.einsum("nji,njk->nik", ref.base_rot, kin.base_rot)
    cos_angle = np.clip((np.trace(relative, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return {
        "com": np.linalg.norm(ref.com - kin.com, axis=1),
        "orientation": np.arccos(cos_angle),
        "feet": np.linalg.norm(ref.feet - kin.feet, axis=2).mean(axis=1),
    }
