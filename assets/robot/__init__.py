"""The Unitree A1: constants, the URDF, the robot model, rotations, kinematics and leg IK."""
