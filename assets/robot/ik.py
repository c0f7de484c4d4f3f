"""Analytic inverse kinematics of an A1 leg (hip about x, thigh and calf about y).

All lengths and offsets come from the parsed URDF; the function refuses a leg structure it
does not solve rather than returning wrong angles.
"""

from __future__ import annotations

import functools

import numpy as np

from quadmimic.assets.robot.model import RobotDescription

_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])


@functools.lru_cache(maxsize=8)
def leg_geometry(robot: RobotDescription) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Hip origins (4, 3), signed hip-to-thigh offsets l1 (4,), thigh and calf lengths (4,)
    (read-only arrays; cached per robot: the retargeter's IK asks for them thousands of times,
    and the structure checks cost more than the IK of a small batch)."""
    axes_ok = np.allclose(robot.joint_axis[:, 0], _X) and np.allclose(robot.joint_axis[:, 1:], _Y)
    frames_ok = np.allclose(robot.joint_frame, np.eye(3))
    thigh = robot.joint_origin[:, 1]
    knee = robot.joint_origin[:, 2]
    offsets_ok = (
        np.allclose(thigh[:, [0, 2]], 0.0)
        and np.allclose(knee[:, :2], 0.0)
        and np.allclose(robot.foot_offset[:, :2], 0.0)
    )
    if not (axes_ok and frames_ok and offsets_ok):
        raise ValueError("leg IK supports the A1 structure only (hip about x, thigh/calf about y)")
    tables = (robot.joint_origin[:, 0], thigh[:, 1], -knee[:, 2], -robot.foot_offset[:, 2])
    for table in tables:
        table.flags.writeable = False
    return tables


def leg_ik(robot: RobotDescription, feet_base: np.ndarray) -> np.ndarray:
    """Joint angles (N, 12) placing the foot centres at ``feet_base`` (N, 4, 3), base frame.

    Unreachable targets are projected onto the workspace boundary (straight knee, or the
    leg's minimum hip-plane length), so the result is always a valid configuration.
    """
    hip_origin, l1, l2, l3 = leg_geometry(robot)
    p = feet_base - hip_origin[None]
    px, py, pz = p[..., 0], p[..., 1], p[..., 2]
    r2 = py**2 + pz**2
    length = np.sqrt(np.maximum(r2 - l1**2, 1e-12))
    hip = np.arctan2(pz, py) - np.arctan2(-length, l1)
    d2 = px**2 + length**2
    cos_knee = np.clip((d2 - l2**2 - l3**2) / (2.0 * l2 * l3), -1.0, 1.0)
    knee = -np.arccos(cos_knee)
    vx = -l3 * np.sin(knee)
    vz = -l2 - l3 * np.cos(knee)
    thigh = np.arctan2(px, -length) - np.arctan2(vx, vz)
    thigh = (thigh + np.pi) % (2.0 * np.pi) - np.pi
    hip = (hip + np.pi) % (2.0 * np.pi) - np.pi
    return np.stack([hip, thigh, knee], axis=-1).reshape(len(feet_base), 12)
