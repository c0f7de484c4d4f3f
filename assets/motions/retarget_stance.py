"""Foot targets into the A1's reach and stance feet locked in place (retargeting steps 4-6).

:func:`project_reachable` moves targets into the bounded workspace; :func:`reachable_locks`
locks each contact run to one ground point and finds the trunk pose and bounded joints that
hold it (see :mod:`quadmimic.assets.motions.retarget` for the whole pipeline).
"""

from __future__ import annotations

import numpy as np

from quadmimic.assets.motions.retarget_contacts import lock_stance, run_mean, run_median
from quadmimic.assets.motions.retarget_filters import gaussian_lowpass
from quadmimic.assets.motions.retarget_ik import (
    STANCE_WEIGHTS,
    SWING_WEIGHTS,
    bounded_leg_ik,
    whole_body_ik,
)
from quadmimic.assets.motions.retarget_separation import separate_locks
from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_UPPER
from quadmimic.assets.robot.ik import leg_ik
from quadmimic.assets.robot.kinematics import foot_positions
from quadmimic.assets.robot.model import RobotDescription
from quadmimic.assets.robot.rotations import matrix_to_quat, matrix_to_rotvec, rotvec_to_matrix


def project_reachable(
    robot: RobotDescription,
    raw: np.ndarray,
    contacts: np.ndarray,
    pos: np.ndarray,
    rot: np.ndarray,
    quat: np.ndarray,
    clearance: float,
    passes: int = 2,
) -> np.ndarray:
    """Move foot targets into the A1's bounded workspace (the dog reaches further).

    Each target becomes the foot of the analytic IK clipped to the bounds: not the nearest
    reachable point, but a continuous function of the target, so a swing that leaves the
    workspace (a rear leg swept far back, legs crossing in a turn) stays a smooth swing. A
    swing foot this brings below the swing clearance is raised again and re-projected;
    contact frames keep their height (the trunk moves for them in :func:`whole_body_ik`).
    """
    floor = robot.foot_radius + clearance
    out = raw
    for _ in range(passes):
        feet_base = np.einsum("nji,nlj->nli", rot, out - pos[:, None, :])
        joints = np.clip(leg_ik(robot, feet_base), JOINT_LOWER, JOINT_UPPER)
        out = foot_positions(robot, pos, quat, joints)
        out[..., 2] = np.where(contacts, raw[..., 2], np.maximum(out[..., 2], floor))
    return out


def reachable_locks(
    robot: RobotDescription,
    raw: np.ndarray,
    contacts: np.ndarray,
    labels: np.ndarray,
    pos: np.ndarray,
    rot: np.ndarray,
    fps: float,
    trunk_cutoff_hz: float,
    rounds: int = 4,
    iterations: int = 4,
    tolerance: float = 1e-3,
    hold: float = 1e-3,
    stance_gap: float = -1.0,
    gap_window: int = 6,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Foot targets with each contact run locked to one point, and the pose that holds it.

    The lock starts at the run's median. :func:`whole_body_ik` finds how far the trunk has to
    move (per frame) to keep the locks reachable within the joint bounds; that correction is
    low-passed (``trunk_cutoff_hz``) so the trunk does not jitter, and the legs are solved
    again with the trunk fixed. Where a lock is still missed at some frames of its run, the
    lock moves by the mean miss of those frames (alternating projections onto the frames'
    reachable sets). Planted feet of a pair or a side nearer than ``stance_gap`` (runs that
    overlap in time or come within ``gap_window`` frames) have their locks moved apart, at the
    start and after every such move (:func:`~quadmimic.assets.motions.retarget_separation.
    separate_locks`; ``stance_gap`` <= 0: never). Contact frames still more than ``hold`` off
    their lock are turned into swing frames. Returns targets, trunk position, rotation,
    joints, the contacts and (T, 4) bool: the contact frames whose lock the gap moved.
    """

    def separated(locks: np.ndarray) -> np.ndarray:
        heading = rot[:, :2, 0] / np.linalg.norm(rot[:, :2, 0], axis=-1, keepdims=True)
        locks, moved = separate_locks(locks, labels, heading, stance_gap, gap_window)
        gapped[:] |= moved
        return locks

    gapped = np.zeros(contacts.shape, dtype=bool)
    locks = separated(run_median(raw[..., :2], labels))
    weights = np.where(contacts[..., None], STANCE_WEIGHTS, SWING_WEIGHTS)
    targets = lock_stance(raw, contacts, locks, robot.foot_radius)
    feet_base = np.einsum("nji,nlj->nli", rot, targets - pos[:, None, :])
    joints = bounded_leg_ik(robot, feet_base, weights, rot)
    for _ in range(rounds):
        feet = foot_positions(robot, pos, matrix_to_quat(rot), joints)
        if not (contacts & (np.linalg.norm(feet[..., :2] - locks, axis=-1) > tolerance)).any():
            break
        # Only frames where a foot misses its target need the trunk to move; the rest stay.
        rows = np.flatnonzero((np.linalg.norm(feet - targets, axis=-1) > tolerance).any(1))
        pos_w, rot_w = pos.copy(), rot.copy()
        pos_w[rows], rot_w[rows], _ = whole_body_ik(
            robot, targets[rows], weights[rows], pos[rows], rot[rows], joints[rows]
        )
        shift = gaussian_lowpass(pos_w - pos, fps, trunk_cutoff_hz)
        turn = matrix_to_rotvec(rot_w @ np.swapaxes(rot, 1, 2))
        pos = pos + shift
        rot = rotvec_to_matrix(gaussian_lowpass(turn, fps, trunk_cutoff_hz)) @ rot
        for _ in range(iterations + 1):
            feet_base = np.einsum("nji,nlj->nli", rot, targets - pos[:, None, :])
            joints = bounded_leg_ik(robot, feet_base, weights, rot)
            feet_miss = _miss(robot, pos, rot, joints, locks)
            # A stance foot the leg cannot reach lifts in place (that is take-off); only a
            # horizontal miss means the lock itself is out of reach.
            bad = contacts & (np.linalg.norm(feet_miss, axis=-1) > tolerance)
            if not bad.any():
                break
            locks = separated(locks + run_mean(feet_miss, labels, bad.astype(float)))
            targets = lock_stance(raw, contacts, locks, robot.foot_radius)
    # Last resort: contact frames that still cannot hold their lock (a leg crossing under a
    # turning trunk, beyond the hip-roll bound) become swing frames, lifted to the swing
    # clearance, so the foot steps instead of skating.
    unheld = contacts & (np.linalg.norm(_miss(robot, pos, rot, joints, locks), axis=-1) > hold)
    if unheld.any():
        contacts = contacts & ~unheld
        targets = lock_stance(raw, contacts, locks, robot.foot_radius)
        weights = np.where(contacts[..., None], STANCE_WEIGHTS, SWING_WEIGHTS)
        feet_base = np.einsum("nji,nlj->nli", rot, targets - pos[:, None, :])
        joints = bounded_leg_ik(robot, feet_base, weights, rot)
    return targets, pos, rot, joints, contacts, gapped & contacts


def _miss(robot, pos, rot, joints, locks) -> np.ndarray:
    """Horizontal foot-to-lock offsets (T, 4, 2) of a pose."""
    return foot_positions(robot, pos, matrix_to_quat(rot), joints)[..., :2] - locks
