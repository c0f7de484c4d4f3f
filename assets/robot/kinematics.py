"""Batched forward kinematics of the A1, from the URDF parameters.

One implementation serves the reference clips (derived CoM / feet per frame), the motion
generator and every simulator backend (observations and rewards are computed from the
generalized state), so the task sees the same quantities whichever engine produced the state.
:func:`forward_kinematics`, :func:`com_velocity` and :func:`trunk_corners` take numpy arrays
or torch tensors (any device, float32 or float64) and compute with the inputs' library
(:mod:`quadmimic.assets.array_ops`); the robot's tables follow the inputs to their device.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from quadmimic.assets.array_ops import constant, namespace
from quadmimic.assets.robot.a1 import NOMINAL_POSE, TRUNK_CORNERS
from quadmimic.assets.robot.model import RobotDescription, load_robot
from quadmimic.assets.robot.rotations import cross, quat_to_matrix, skew

IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True, eq=False)
class Kinematics:
    """FK results for a batch of N states (numpy arrays or tensors, as the inputs were)."""

    base_rot: np.ndarray  # (N, 3, 3)
    com: np.ndarray  # (N, 3) whole-robot centre of mass, world frame
    feet: np.ndarray  # (N, 4, 3) foot sphere centres, world frame
    joint_pos_world: np.ndarray  # (N, 4, 3, 3) joint origins
    joint_axis_world: np.ndarray  # (N, 4, 3, 3)
    link_com_world: np.ndarray  # (N, 4, 3, 3)


@functools.lru_cache(maxsize=8)
def _axis_tables(robot: RobotDescription) -> tuple[np.ndarray, np.ndarray]:
    skew_axis = skew(robot.joint_axis)
    return skew_axis, skew_axis @ skew_axis


def _rotations(k: np.ndarray, k_sq: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues with precomputed K and K²: (4, 3, 3) each, angle (N, 4) -> (N, 4, 3, 3)."""
    xp = namespace(angle, k)
    s = xp.sin(angle)[..., None, None]
    c = xp.cos(angle)[..., None, None]
    return xp.eye(3) + s * k + (1.0 - c) * k_sq


def _rotate(xp, rot: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """``einsum("nlij,lj->nli", rot, vectors)``: per leg l, frames (N, 4, 3, 3) times a vector
    (4, 3). For float64 numpy it is written out: numpy's einsum takes ~4x as long here, and
    the sum is taken in the order its SIMD loop takes it, (x0 + x2) + x1, plus 0.0 (its
    accumulators start at +0, so an exact zero comes out +0), which gives the same bits (a
    test holds the two equal)."""
    if xp is not np or rot.dtype != np.float64:
        return xp.einsum("nlij,lj->nli", rot, vectors)
    v = vectors[None, :, None, :]
    return (rot[..., 0] * v[..., 0] + rot[..., 2] * v[..., 2]) + rot[..., 1] * v[..., 1] + 0.0


def forward_kinematics(
    robot: RobotDescription, base_pos: np.ndarray, base_quat: np.ndarray, joint_pos: np.ndarray
) -> Kinematics:
    """FK of N states: base position (N, 3), quaternion wxyz (N, 4), joint angles (N, 12)."""
    xp = namespace(base_pos, base_quat, joint_pos)
    base_rot, feet, joint_world, axis_world, com_world = _chain(
        xp, robot, base_pos, base_quat, joint_pos, full=True
    )
    trunk_com = base_pos + base_rot @ constant(xp, robot.trunk_com)
    com = (
        robot.trunk_mass * trunk_com
        + xp.einsum("lk,nlki->ni", constant(xp, robot.link_mass), com_world)
    ) / robot.total_mass
    return Kinematics(base_rot, com, feet, joint_world, axis_world, com_world)


def foot_positions(
    robot: RobotDescription, base_pos: np.ndarray, base_quat: np.ndarray, joint_pos: np.ndarray
) -> np.ndarray:
    """The feet (N, 4, 3) of :func:`forward_kinematics` (the same values), computing nothing
    else: the retargeter's IK loops ask for feet only, hundreds of times a clip."""
    xp = namespace(base_pos, base_quat, joint_pos)
    return _chain(xp, robot, base_pos, base_quat, joint_pos, full=False)[1]


def _chain(xp, robot: RobotDescription, base_pos, base_quat, joint_pos, full: bool) -> tuple:
    """Base rotation, feet, joint origins and, if ``full``, joint axes and link CoMs (world)."""
    # The robot's tables on the inputs' device: the numpy arrays themselves for numpy.
    joint_origin, joint_frame = constant(xp, robot.joint_origin), constant(xp, robot.joint_frame)
    joint_axis, link_com = constant(xp, robot.joint_axis), constant(xp, robot.link_com)
    n = base_pos.shape[0]
    base_rot = quat_to_matrix(base_quat)
    q = joint_pos.reshape(n, 4, 3)
    parent_rot = xp.broadcast_to(base_rot[:, None], (n, 4, 3, 3))
    parent_pos = xp.broadcast_to(base_pos[:, None], (n, 4, 3))
    joint_world = xp.empty((n, 4, 3, 3))
    axis_world = xp.empty((n, 4, 3, 3)) if full else None
    com_world = xp.empty((n, 4, 3, 3)) if full else None
    axis_k, axis_k_sq = (constant(xp, table) for table in _axis_tables(robot))
    for level in range(3):
        pos = parent_pos + _rotate(xp, parent_rot, joint_origin[:, level])
        frame = parent_rot @ joint_frame[None, :, level]
        rot = frame @ _rotations(axis_k[:, level], axis_k_sq[:, level], q[:, :, level])
        joint_world[:, :, level] = pos
        if full:
            axis_world[:, :, level] = _rotate(xp, frame, joint_axis[:, level])
            com_world[:, :, level] = pos + _rotate(xp, rot, link_com[:, level])
        parent_rot, parent_pos = rot, pos
    feet = parent_pos + _rotate(xp, parent_rot, constant(xp, robot.foot_offset))
    return base_rot, feet, joint_world, axis_world, com_world


def com_velocity(
    robot: RobotDescription,
    kin: Kinematics,
    base_pos: np.ndarray,
    base_lin_vel: np.ndarray,
    base_ang_vel: np.ndarray,
    joint_vel: np.ndarray,
) -> np.ndarray:
    """World-frame CoM velocity from the base twist (world frame) and joint velocities.

    Each joint k of a leg moves the mass below it: its contribution is
    qd_k * a_k x (sum_{i>=k} m_i c_i - (sum_{i>=k} m_i) o_k), summed and divided by the mass.
    """
    xp = namespace(base_pos, base_lin_vel, base_ang_vel, joint_vel)
    n = base_pos.shape[0]
    masses = constant(xp, robot.link_mass)[None, :, :, None]
    weighted = masses * kin.link_com_world
    below_moment = xp.flip(xp.cumsum(xp.flip(weighted, 2), 2), 2)
    below_mass = xp.flip(xp.cumsum(xp.flip(masses, 2), 2), 2)
    lever = below_moment - below_mass * kin.joint_pos_world
    joint_term = cross(kin.joint_axis_world, lever) * joint_vel.reshape(n, 4, 3, 1)
    return (
        base_lin_vel
        + cross(base_ang_vel, kin.com - base_pos)
        + joint_term.sum(axis=(1, 2)) / robot.total_mass
    )


def trunk_corners(kin: Kinematics, base_pos: np.ndarray) -> np.ndarray:
    """World positions (N, 8, 3) of the corners of the trunk's collision box."""
    xp = namespace(base_pos, kin.base_rot)
    return base_pos[:, None, :] + xp.einsum(
        "nij,kj->nki", kin.base_rot, constant(xp, TRUNK_CORNERS)
    )


def standing_height(
    robot: RobotDescription | None = None, joint_pos: np.ndarray = NOMINAL_POSE
) -> float:
    """Base height at which the feet of ``joint_pos`` rest on the ground, level trunk."""
    robot = robot or load_robot()
    kin = forward_kinematics(robot, np.zeros((1, 3)), IDENTITY_QUAT[None], joint_pos[None])
    return float(robot.foot_radius - kin.feet[0, :, 2].min())
