"""The imitation task of the paper (Sec. III-B), vectorised over N envs: what the robot's
state means against its reference (the observation is :mod:`quadmimic.envs.observation`).

Reward terms (each reported under ``reward/<term>``):
``com = w1 exp(-k1 |x̄-x|²)``, ``orientation = w2 exp(-k2 |R̄-R|²_F)``,
``feet = w3 exp(-k3 Σ_feet |ē-e|²)``. Their sum is at most w1 + w2 + w3 = 1.35.

Every function takes numpy arrays or torch tensors (any device, float32 or float64) and
computes with the inputs' library on their device (:mod:`quadmimic.assets.array_ops`), so the
task can run where a GPU backend keeps its state, with no host copy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadmimic.assets.array_ops import namespace
from quadmimic.assets.robot.kinematics import Kinematics, com_velocity, forward_kinematics
from quadmimic.assets.robot.model import RobotDescription
from quadmimic.envs.config import RewardConfig, TaskConfig
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.envs.state import MotionState, SimState

REWARD_TERMS = ("com", "orientation", "feet")


@dataclass(frozen=True, eq=False)
class RobotFeatures:
    """Task-space quantities of the simulated robots, computed from the generalized state."""

    kin: Kinematics
    com_vel: np.ndarray
    gyro: np.ndarray


def robot_features(robot: RobotDescription, state: SimState) -> RobotFeatures:
    """Kinematics, CoM velocity and gyro reading of the simulated robots."""
    xp = namespace(state.base_pos, state.base_ang_vel)
    kin = forward_kinematics(robot, state.base_pos, state.base_quat, state.joint_pos)
    com_vel = com_velocity(
        robot, kin, state.base_pos, state.base_lin_vel, state.base_ang_vel, state.joint_vel
    )
    gyro = xp.einsum("nji,nj->ni", kin.base_rot, state.base_ang_vel)
    return RobotFeatures(kin, com_vel, gyro)


def query_window(
    motions: MotionLibrary, clip_ids: np.ndarray, times: np.ndarray, offsets: tuple[float, ...]
) -> tuple[MotionState, MotionState]:
    """Reference now and at ``times + offsets`` with one library query (``offsets``: a tuple,
    or an array of the namespace of ``times``).

    Returns (current (N,), window (N * len(offsets),) ordered env-major).
    """
    xp = namespace(clip_ids, times)
    n, k = len(clip_ids), len(offsets)
    query_times = xp.concatenate([times, (times[:, None] + xp.asarray(offsets)).ravel()])
    query_clips = xp.concatenate([clip_ids, xp.repeat(clip_ids, k)])
    ref = motions.query(query_clips, query_times)
    return ref.take(slice(None, n)), ref.take(slice(n, None))


def reward_terms(
    config: RewardConfig, features: RobotFeatures, ref: MotionState
) -> dict[str, np.ndarray]:
    """Weighted reward terms (N,) each; their sum is the reward."""
    kin = features.kin
    xp = namespace(kin.com, ref.com)
    com_err = xp.sum((ref.com - kin.com) ** 2, axis=1)
    rot_err = xp.sum((ref.base_rot - kin.base_rot) ** 2, axis=(1, 2))
    feet_err = xp.sum((ref.feet - kin.feet) ** 2, axis=(1, 2))
    return {
        "com": config.com_weight * xp.exp(-config.com_sensitivity * com_err),
        "orientation": config.orientation_weight
        * xp.exp(-config.orientation_sensitivity * rot_err),
        "feet": config.feet_weight * xp.exp(-config.feet_sensitivity * feet_err),
    }


def tracking_errors(features: RobotFeatures, ref: MotionState) -> dict[str, np.ndarray]:
    """Unweighted tracking errors (N,) each, in physical units, for evaluation.

    ``com``: CoM distance (m); ``orientation``: geodesic angle between the base rotations
    (rad); ``feet``: mean foot distance over the four feet (m).
    """
    kin = features.kin
    xp = namespace(kin.com, ref.com)
    relative = xp.einsum("nji,njk->nik", ref.base_rot, kin.base_rot)
    cos_angle = xp.clip((xp.trace(relative, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return {
        "com": xp.linalg.norm(ref.com - kin.com, axis=1),
        "orientation": xp.arccos(cos_angle),
        "feet": xp.linalg.norm(ref.feet - kin.feet, axis=2).mean(axis=1),
    }


def early_termination(config: TaskConfig, bad_contact: np.ndarray, errors: dict) -> np.ndarray:
    """(N,) bool: episodes that end now, by a forbidden contact (when ``early_termination``
    is on) or by a tracking error of :func:`tracking_errors` beyond its bound in
    ``config.termination``."""
    terminated = bad_contact & config.early_termination
    bounds = config.termination
    for name, bound in (
        ("com", bounds.com_error),
        ("orientation", bounds.orientation_error),
        ("feet", bounds.feet_error),
    ):
        if bound is not None:
            terminated = terminated | (errors[name] > bound)
    return terminated
