"""Random robot states around the nominal pose, for tests that compare two ways of computing
the same thing on them (two backends, numpy and torch)."""

from __future__ import annotations

import numpy as np

from quadmimic.assets.robot.a1 import NOMINAL_POSE
from quadmimic.envs.state import SimState


def random_states(
    n: int,
    seed: int = 0,
    height: float = 0.6,
    joint_spread: float = 0.3,
    lin_vel: float = 0.5,
    ang_vel: float = 0.5,
    joint_vel: float = 1.0,
) -> SimState:
    """``n`` states: base ~``height`` m up (σ 0.3 m), any orientation, joints σ
    ``joint_spread`` rad about the nominal pose, Gaussian velocities of the given σ."""
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=(n, 4))
    return SimState(
        rng.normal(0.0, 0.3, (n, 3)) + np.array([0.0, 0.0, height]),
        quat / np.linalg.norm(quat, axis=1, keepdims=True),
        NOMINAL_POSE + rng.normal(0.0, joint_spread, (n, 12)),
        rng.normal(0.0, lin_vel, (n, 3)),
        rng.normal(0.0, ang_vel, (n, 3)),
        rng.normal(0.0, joint_vel, (n, 12)),
    )
