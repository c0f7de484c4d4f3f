from __future__ import annotations

import numpy as np

from quadmimic.assets.robot.rotations import (
    quat_from_yaw,
    quat_multiply,
    quat_normalize,
    quat_slerp,
    quat_to_matrix,
    quat_to_rotvec_delta,
    rotation_angle_between,
)


def test_matrix_is_a_rotation():
    q = quat_normalize(np.random.default_rng(0).normal(size=(100, 4)))
    r = quat_to_matrix(q)
    np.testing.assert_allclose(
        r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


def test_slerp_endpoints_midpoint_and_unit_norm():
    q0 = quat_from_yaw(np.array([0.0]))
    q1 = quat_from_yaw(np.array([1.0]))
    np.testing.assert_allclose(quat_slerp(q0, q1, np.array([0.0])), q0, atol=1e-12)
    np.testing.assert_allclose(quat_slerp(q0, q1, np.array([1.0])), q1, atol=1e-12)
    np.testing.assert_allclose(
        quat_slerp(q0, q1, np.array([0.5])), quat_from_yaw(np.array([0.5])), atol=1e-12
    )
    rng = np.random.default_rng(1)
    a, b = quat_normalize(rng.normal(size=(500, 4))), quat_normalize(rng.normal(size=(500, 4)))
    out = quat_slerp(a, b, rng.uniform(size=500))
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-12)


def test_slerp_takes_the_short_arc_and_constant_speed():
    q0 = quat_from_yaw(np.array([0.0]))
    q1 = -quat_from_yaw(np.array([0.4]))  # same rotation, opposite hemisphere
    angles = [
        rotation_angle_between(
            quat_to_matrix(q0), quat_to_matrix(quat_slerp(q0, q1, np.array([t])))
        )[0]
        for t in (0.25, 0.5, 0.75)
    ]
    np.testing.assert_allclose(angles, [0.1, 0.2, 0.3], atol=1e-9)


def test_rotvec_delta_inverts_composition():
    rng = np.random.default_rng(2)
    q0 = quat_normalize(rng.normal(size=(50, 4)))
    v = rng.normal(scale=0.5, size=(50, 3))
    angle = np.linalg.norm(v, axis=1, keepdims=True)
    dq = np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * v / angle], axis=1)
    np.testing.assert_allclose(quat_to_rotvec_delta(q0, quat_multiply(dq, q0)), v, atol=1e-9)
