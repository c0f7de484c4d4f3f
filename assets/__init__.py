"""The benchmark's inputs: the robot and the reference motions, and where data is kept.

- :mod:`quadmimic.assets.robot`: the Unitree A1 from its one URDF (every A1 constant in
  :mod:`~quadmimic.assets.robot.a1`), its kinematics and leg IK;
- :mod:`quadmimic.assets.motions`: the clip file format, the procedural generator, the
  named datasets, retargeting and importers of real motion files, and quality checks;
- :mod:`quadmimic.assets.storage`: the data directory and the one way files are written
  (atomically) and locked.
- :mod:`quadmimic.assets.array_ops`: the array library (numpy, or torch for tensors) the
  kinematics and the task compute with.

Nothing here imports another quadmimic package: the task (``envs``) and everything above it
read these inputs, never the other way round.
"""
