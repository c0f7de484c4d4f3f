"""The A1's MuJoCo specification: the URDF's bodies and collision geometry on a floor.

One place builds it, so the simulator (:func:`quadmimic.envs.backends.mujoco_model.
build_model`, which adds actuators, sensors and the physics options) and the clip
feasibility check (:mod:`quadmimic.assets.motions.feasibility`) see the same geoms.
"""

from __future__ import annotations

from quadmimic.assets.robot.a1 import FOOT_LINKS, JOINT_NAMES, TRUNK_LINK
from quadmimic.assets.robot.model import load_robot

FLOOR = "floor"
ROOT_JOINT = "root"
FOOT_GEOMS = tuple(name.replace("_toe", "_foot") for name in FOOT_LINKS)


def robot_spec():
    """An ``mujoco.MjSpec`` of the A1 (free joint ``root`` on the trunk, the foot spheres
    named :data:`FOOT_GEOMS`) standing on the plane :data:`FLOOR`, visual geoms dropped.

    The floor's friction, priority and contact softness are the simulator's to set."""
    import mujoco

    robot = load_robot()
    spec = mujoco.MjSpec.from_file(str(robot.urdf_path))
    spec.compiler.discardvisual = True
    spec.body(TRUNK_LINK).add_freejoint(name=ROOT_JOINT)
    for link, geom_name in zip(FOOT_LINKS, FOOT_GEOMS, strict=True):
        body = spec.body(link)
        spheres = [g for g in body.geoms if g.type == mujoco.mjtGeom.mjGEOM_SPHERE]
        if len(spheres) != 1:
            raise ValueError(f"{robot.urdf_path}: expected one sphere collision on {link}")
        spheres[0].name = geom_name
    spec.worldbody.add_geom(name=FLOOR, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05])
    return spec


def add_floor_contact(spec, friction: float, timeconst: float) -> None:
    """The floor's contact on ``spec``: its sliding ``friction`` (torsion and rolling fixed),
    its priority over the robot's geoms (the floor's friction is the pair's), and MuJoCo's
    contact time constant ``timeconst`` (s, critically damped)."""
    floor = spec.geom(FLOOR)
    floor.friction = [friction, 0.005, 0.0001]
    floor.priority = 1
    floor.solref = [timeconst, 1.0]


def add_position_servos(spec, kp: float, kd: float) -> None:
    """A PD position servo on every joint of ``spec``, in :data:`JOINT_NAMES` order: torque
    ``kp (target - q) - kd q̇``, clipped at the URDF's effort limit."""
    import mujoco

    for name, effort in zip(JOINT_NAMES, load_robot().effort_limit, strict=True):
        act = spec.add_actuator(name=name, target=name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm[0] = kp
        act.biasprm[:3] = [0.0, -kp, -kd]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-effort, effort]
