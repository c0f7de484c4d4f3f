"""Inverse kinematics under the paper's joint bounds, for retargeting (A1 legs).

:func:`bounded_leg_ik` solves each leg with the trunk fixed; :func:`whole_body_ik` also lets
the trunk move a little (regularised toward its reference), which is what keeps a stance
foot in place when the source animal's trunk would carry the A1's hip out of the leg's
bounded workspace. Both weigh the foot error per axis in the world frame, with separate
weights for a foot above and below its target (``SWING_WEIGHTS``, ``STANCE_WEIGHTS``).
"""

from __future__ import annotations

import numpy as np

from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_UPPER
from quadmimic.assets.robot.ik import leg_geometry, leg_ik
from quadmimic.assets.robot.model import RobotDescription
from quadmimic.assets.robot.rotations import rotvec_to_matrix, skew

# Error weights: x, y, z with the foot above its target, z with the foot below it.
SWING_WEIGHTS = np.array([1.0, 1.0, 5.0, 5.0])
STANCE_WEIGHTS = np.array([5.0, 5.0, 1.0, 25.0])


def _leg_fk(q: np.ndarray, l1, l2, l3) -> tuple[np.ndarray, np.ndarray]:
    """Foot (..., 3) relative to the hip origin and its Jacobian (..., 3, 3) for A1 legs."""
    q0, q1, q2 = q[..., 0], q[..., 1], q[..., 2]
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
    sx, sz = -l2 * s1 - l3 * s12, -l2 * c1 - l3 * c12  # sagittal foot, before the hip roll
    c0, s0 = np.cos(q0), np.sin(q0)
    vy = np.broadcast_to(l1, sx.shape)
    # Filled in place: np.stack costs more than the arithmetic at these sizes.
    foot = np.empty((*sx.shape, 3))
    foot[..., 0] = sx
    foot[..., 1] = vy * c0 - sz * s0
    foot[..., 2] = vy * s0 + sz * c0
    jac = np.empty((*sx.shape, 3, 3))  # columns: d foot / d q0, q1, q2
    jac[..., 0, 0] = 0.0
    jac[..., 1, 0] = -vy * s0 - sz * c0
    jac[..., 2, 0] = vy * c0 - sz * s0
    dz1, dz2 = l2 * s1 + l3 * s12, l3 * s12
    jac[..., 0, 1] = -l2 * c1 - l3 * c12
    jac[..., 1, 1] = -dz1 * s0
    jac[..., 2, 1] = dz1 * c0
    jac[..., 0, 2] = -l3 * c12
    jac[..., 1, 2] = -dz2 * s0
    jac[..., 2, 2] = dz2 * c0
    return foot, jac


def bounded_leg_ik(
    robot: RobotDescription,
    feet_base: np.ndarray,
    weights: np.ndarray | None = None,
    base_rot: np.ndarray | None = None,
    iterations: int = 40,
) -> np.ndarray:
    """Joint angles (N, 12) within the paper's bounds placing the feet nearest ``feet_base``.

    Where the analytic IK is inside the bounds it is exact and kept. Elsewhere (the target is
    outside the bounded workspace) the start is a clamped analytic solution, clamped joint by
    joint (hip roll, then knee, then thigh, re-solving the knee if the thigh was clamped;
    clipping all joints at once can land in a poor corner of the box), refined by damped
    least squares with an active set (a joint held at a bound it is pushed against). The
    start varies continuously with the target, so consecutive frames stay in one basin.
    ``weights`` (broadcast to (N, 4, 4)) weigh the x, y error and the z error with the foot
    above / below its target: by default ``SWING_WEIGHTS``, height first, so an unreachable
    swing foot keeps its height and falls short horizontally instead of skimming the ground;
    ``STANCE_WEIGHTS`` put xy first and make sinking costly, so a stance foot the leg cannot
    reach lifts off in place rather than sliding or going under the ground. The weights act
    along the world axes when ``base_rot`` (N, 3, 3) is given, else along the base axes.
    """
    hip_origin, l1, l2, l3 = leg_geometry(robot)
    n = len(feet_base)
    lo, hi = JOINT_LOWER.reshape(4, 3), JOINT_UPPER.reshape(4, 3)
    q = leg_ik(robot, feet_base).reshape(n, 4, 3)
    target = feet_base - hip_origin
    outside = ((q < lo - 1e-12) | (q > hi + 1e-12)).any(axis=-1)
    rows, legs = np.nonzero(outside)
    q = np.clip(q, lo, hi)
    if len(rows) == 0:
        return q.reshape(n, 12)
    goal = target[rows, legs]
    weight = np.broadcast_to(
        SWING_WEIGHTS if weights is None else weights, (*feet_base.shape[:2], 4)
    )[rows, legs]
    frame = np.broadcast_to(np.eye(3), (len(rows), 3, 3)) if base_rot is None else base_rot[rows]
    geometry = (l1[legs], l2[legs], l3[legs], lo[legs], hi[legs])
    start = _clamped_analytic(q[rows, legs, 0], goal, geometry)
    q[rows, legs] = _bounded_search(start, goal, weight, frame, geometry, iterations)
    return q.reshape(n, 12)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def _clamped_analytic(hip: np.ndarray, goal: np.ndarray, geometry) -> np.ndarray:
    """Joint-by-joint clamped IK: ``hip`` already clipped, then knee, thigh, knee again."""
    _, l2, l3, lo, hi = geometry
    c, s = np.cos(hip), np.sin(hip)
    px = goal[:, 0]
    pz = -s * goal[:, 1] + c * goal[:, 2]  # the target in the leg plane of the clipped hip
    cos_knee = (px**2 + pz**2 - l2**2 - l3**2) / (2.0 * l2 * l3)
    knee = np.clip(-np.arccos(np.clip(cos_knee, -1.0, 1.0)), lo[:, 2], hi[:, 2])
    vx, vz = -l3 * np.sin(knee), -l2 - l3 * np.cos(knee)
    thigh_free = _wrap(np.arctan2(px, pz) - np.arctan2(vx, vz))
    thigh = np.clip(thigh_free, lo[:, 1], hi[:, 1])
    # A clamped thigh: point the calf from the (now fixed) knee at the target.
    kx, kz = -l2 * np.sin(thigh), -l2 * np.cos(thigh)
    knee_fixed = _wrap(np.arctan2(px - kx, pz - kz) - np.pi - thigh)
    knee = np.where(thigh != thigh_free, np.clip(knee_fixed, lo[:, 2], hi[:, 2]), knee)
    return np.stack([hip, thigh, knee], axis=-1)


def _leg_cost(q, goal, weight, frame, l1, l2, l3) -> tuple[np.ndarray, ...]:
    """Weighted world error of leg poses: (cost (n,), foot, Jacobian, weighted error, w)."""
    foot, jac = _leg_fk(q, l1, l2, l3)
    err = np.einsum("nij,nj->ni", frame, goal - foot)
    w = _z_weights(weight, err[:, 2])
    err_w = w * err
    return np.sum(err_w**2, axis=-1), jac, err_w, w


def _bounded_search(q, goal, weight, frame, geometry, iterations: int) -> np.ndarray:
    """Levenberg-Marquardt in the weighted world error (``frame`` maps base to world): a step
    is kept only where it lowers the cost (else the damping grows), so it never gets worse."""
    l1, l2, l3, lo, hi = geometry
    damping = np.full(len(q), 1e-3)
    cost, jac, err_w, w = _leg_cost(q, goal, weight, frame, l1, l2, l3)
    for _ in range(iterations):
        jac_w = (w[:, :, None] * frame) @ jac
        grad = np.einsum("nij,ni->nj", jac_w, err_w)
        held = ((q <= lo + 1e-9) & (grad < 0)) | ((q >= hi - 1e-9) & (grad > 0))
        jac_w = jac_w * ~held[:, None, :]
        hess = np.einsum("nij,nik->njk", jac_w, jac_w) + damping[:, None, None] * np.eye(3)
        step = np.linalg.solve(hess, np.einsum("nij,ni->nj", jac_w, err_w)[..., None])[..., 0]
        step = np.clip(step, -0.3, 0.3)  # a trust region: the leg is far from linear
        trial = np.clip(q + step, lo, hi)
        trial_cost, trial_jac, trial_err, trial_w = _leg_cost(
            trial, goal, weight, frame, l1, l2, l3
        )
        better = trial_cost < cost
        q = np.where(better[:, None], trial, q)
        cost = np.where(better, trial_cost, cost)
        jac = np.where(better[:, None, None], trial_jac, jac)
        err_w = np.where(better[:, None], trial_err, err_w)
        w = np.where(better[:, None], trial_w, w)
        damping = np.where(better, damping / 3.0, damping * 5.0)
        # Done where the last accepted step was tiny or the damping says no step helps.
        if np.where(better, np.abs(step).max(axis=-1) < 1e-7, damping > 1e2).all():
            break
    return q


def _z_weights(weight: np.ndarray, err_z: np.ndarray) -> np.ndarray:
    """Per-axis weights (..., 3) from (..., 4) weights and the world z error (target - foot)."""
    out = np.empty((*np.broadcast_shapes(weight.shape[:-1], err_z.shape), 3))
    out[..., 0] = weight[..., 0]
    out[..., 1] = weight[..., 1]
    out[..., 2] = np.where(err_z > 0, weight[..., 3], weight[..., 2])
    return out


def whole_body_ik(
    robot: RobotDescription,
    targets: np.ndarray,
    weights: np.ndarray,
    pos_ref: np.ndarray,
    rot_ref: np.ndarray,
    joints: np.ndarray,
    root_weight: float = 1.0,
    turn_weight: float = 0.5,
    iterations: int = 20,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame, trunk position, a small trunk rotation and bounded joints for foot targets.

    Minimises, independently per frame (all frames at once), the weighted foot errors plus
    ``root_weight`` times the trunk's offset from ``pos_ref`` (m) and ``turn_weight`` times
    its rotation away from ``rot_ref`` (rad), by damped Gauss-Newton with the joints held at
    the paper's bounds when pushed against them. ``targets`` (T, 4, 3) world, ``weights``
    (T, 4, 4) as in :func:`bounded_leg_ik`, ``joints`` (T, 12) the start. Returns the trunk
    position (T, 3), rotation (T, 3, 3) and joints (T, 12).
    """
    hip_origin, l1, l2, l3 = leg_geometry(robot)
    frames = len(targets)
    lo, hi = JOINT_LOWER.reshape(4, 3), JOINT_UPPER.reshape(4, 3)
    q = np.clip(joints.reshape(frames, 4, 3), lo, hi)
    pos = pos_ref.copy()
    turn = np.zeros((frames, 3))
    eye = np.eye(3)
    for _ in range(iterations):
        rot = rotvec_to_matrix(turn) @ rot_ref
        foot_base, jac_base = _leg_fk(q, l1, l2, l3)
        arm = np.einsum("tij,tlj->tli", rot, foot_base + hip_origin)  # foot - trunk, world
        err = targets - (pos[:, None, :] + arm)
        w = _z_weights(weights, err[..., 2])  # (T, 4, 3)
        jac = np.zeros((frames, 18, 18))
        for leg in range(4):
            rows = slice(3 * leg, 3 * leg + 3)
            wl = w[:, leg, :, None]
            jac[:, rows, 0:3] = -wl * eye
            jac[:, rows, 3:6] = wl * skew(arm[:, leg])
            jac[:, rows, 6 + 3 * leg : 9 + 3 * leg] = -wl * (rot @ jac_base[:, leg])
        jac[:, 12:15, 0:3] = -root_weight * eye
        jac[:, 15:18, 3:6] = -turn_weight * eye
        residual = np.concatenate(
            [(w * err).reshape(frames, 12), root_weight * (pos_ref - pos), -turn_weight * turn],
            axis=1,
        )
        jac_t = np.swapaxes(jac, 1, 2)
        grad = (jac_t @ residual[..., None])[..., 0]  # gradient of |r|^2 / 2
        flat = q.reshape(frames, 12)
        held = ((flat <= JOINT_LOWER + 1e-9) & (grad[:, 6:] > 0)) | (
            (flat >= JOINT_UPPER - 1e-9) & (grad[:, 6:] < 0)
        )
        jac[:, :, 6:] *= ~held[:, None, :]
        jac_t = np.swapaxes(jac, 1, 2)
        hess = jac_t @ jac + 1e-4 * np.eye(18)
        step = -np.linalg.solve(hess, jac_t @ residual[..., None])[..., 0]
        step = np.clip(step, -0.2, 0.2)  # a trust region: legs and rotations are not linear
        pos = pos + step[:, 0:3]
        turn = turn + step[:, 3:6]
        q = np.clip(q + step[:, 6:].reshape(frames, 4, 3), lo, hi)
        if np.abs(step).max() < 1e-7:
            break
    return pos, rotvec_to_matrix(turn) @ rot_ref, q.reshape(frames, 12)
