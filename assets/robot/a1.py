"""Every constant of the Unitree A1 that is not read from its URDF, in one place.

Joint order is FR, FL, RR, RL x (hip, thigh, calf) everywhere: clip files, the task's
observations and actions, the simulators. Masses, inertias, joint origins and axes, effort
limits and the foot radius are not here: they are read from ``a1.urdf``
(:func:`quadmimic.assets.robot.model.load_robot`).
"""

from __future__ import annotations

import numpy as np

LEGS = ("FR", "FL", "RR", "RL")
LEG_JOINT_SUFFIXES = ("hip_joint", "upper_joint", "lower_joint")
JOINT_NAMES = tuple(f"{leg}_{suffix}" for leg in LEGS for suffix in LEG_JOINT_SUFFIXES)
NUM_JOINTS = 12

# URDF link names the model and the simulators look up.
TRUNK_LINK = "trunk"
FOOT_LINKS = tuple(f"{leg}_toe" for leg in LEGS)

# Paper, Sec. III-B "Action Space": the nominal pose actions are offsets from, and the joint
# bounds every target is clipped to (tighter than the URDF's hardware stops).
NOMINAL_POSE = np.array([-0.01, 0.75, -1.5, 0.01, 0.75, -1.5, -0.01, 0.75, -1.5, 0.01, 0.75, -1.5])
JOINT_LOWER = np.tile([-0.5, -0.1, -2.1], 4)
JOINT_UPPER = np.tile([0.5, 1.5, -0.5], 4)

# Half sizes of the trunk's collision box in a1.urdf (<box size="0.267 0.194 0.114"/>), and
# its eight corners in the trunk frame: what the ground checks keep above z = 0.
TRUNK_HALF_EXTENTS = np.array([0.1335, 0.097, 0.057])
TRUNK_CORNERS = (
    np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    * TRUNK_HALF_EXTENTS
)

# Horizontal distance from the trunk centre to a hip: how fast the hips move when the trunk
# turns in place (m).
HIP_RADIUS = 0.23

# Velocity limit of the thigh and calf motors in a1.urdf (rad/s; the hip's, 52.4, is looser).
MOTOR_SPEED_LIMIT = 28.6
