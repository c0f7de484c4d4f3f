"""The observation of the imitation task (paper Sec. III-B: 42 + 24 x 8 = 234), in order:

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

:data:`ROBOT_FIELDS` and :data:`REFERENCE_FIELDS` are the one source of this order: the
layout's slices and the vector itself are both built from them.

:func:`observation` takes numpy arrays or torch tensors (:mod:`quadmimic.assets.array_ops`)
and returns the same kind, on the inputs' device, in float32.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadmimic.assets.array_ops import namespace
from quadmimic.envs.state import MotionState, SimState
from quadmimic.envs.task import RobotFeatures

ROBOT_FIELDS = (
    ("com", 3),
    ("base_rot", 9),
    ("joint_pos", 12),
    ("com_vel", 3),
    ("gyro", 3),
    ("joint_vel", 12),
)
REFERENCE_FIELDS = (("joint_pos", 12), ("base_rot", 9), ("com", 3))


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


def heading_rotation(base_rot: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation about z by the yaw of each base rotation (its heading frame)."""
    xp = namespace(base_rot)
    yaw = xp.arctan2(base_rot[:, 1, 0], base_rot[:, 0, 0])
    c, s = xp.cos(yaw), xp.sin(yaw)
    out = xp.zeros((len(yaw), 3, 3))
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
    xp = namespace(state.joint_pos, features.kin.com, window.com)
    n = state.base_pos.shape[0]
    robot = {
        "com": features.kin.com,
        "base_rot": features.kin.base_rot,
        "joint_pos": state.joint_pos,
        "com_vel": features.com_vel,
        "gyro": features.gyro,
        "joint_vel": state.joint_vel,
    }
    reference = {"joint_pos": window.joint_pos, "base_rot": window.base_rot, "com": window.com}
    if frame == "heading":
        com = robot["com"]
        k = len(window.com) // n
        to_heading = xp.swapaxes(heading_rotation(robot["base_rot"]), 1, 2)  # world -> heading
        per_ref = xp.repeat(to_heading, k, axis=0)
        reference["base_rot"] = per_ref @ window.base_rot
        reference["com"] = xp.einsum("nij,nj->ni", per_ref, window.com - xp.repeat(com, k, axis=0))
        robot["base_rot"] = to_heading @ robot["base_rot"]
        robot["com_vel"] = xp.einsum("nij,nj->ni", to_heading, robot["com_vel"])
        robot["com"] = xp.stack([xp.zeros(n), xp.zeros(n), com[:, 2]], axis=1)
    robot_part = xp.concatenate([robot[name].reshape(n, size) for name, size in ROBOT_FIELDS], 1)
    window_rows = [reference[name].reshape(-1, size) for name, size in REFERENCE_FIELDS]
    reference_part = xp.concatenate(window_rows, axis=1).reshape(n, -1)
    return xp.astype(xp.concatenate([robot_part, reference_part], axis=1), xp.float32)
