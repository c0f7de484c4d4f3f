"""The Unitree A1 as the task sees it, read from the one URDF.

Masses, centres of mass, joint origins and axes, torque limits and the foot radius all come
from ``a1.urdf`` (:mod:`quadmimic.assets.robot.urdf`); links attached by fixed joints (imu,
shoulder caps, toes) are merged into their moving parent, as MuJoCo's compiler does, so the
kinematics here and in every simulator describe the same bodies. The constants that are not
in the URDF (joint order, nominal pose, the paper's joint bounds) are in
:mod:`quadmimic.assets.robot.a1`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadmimic.assets.robot.a1 import FOOT_LINKS, LEG_JOINT_SUFFIXES, LEGS, TRUNK_LINK
from quadmimic.assets.robot.urdf import URDFError, UrdfJoint, UrdfLink, a1_urdf_path, parse_urdf


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """Kinematic and inertial parameters of the A1, stacked per leg (index order = LEGS).

    Per leg, level k = 0, 1, 2 is the hip, thigh and calf joint: ``joint_origin[leg, k]`` and
    ``joint_frame[leg, k]`` place that joint in its parent link's frame, ``joint_axis`` is in
    the joint's own frame, ``link_mass`` / ``link_com`` describe the link the joint moves.
    """

    urdf_path: Path
    trunk_mass: float
    trunk_com: np.ndarray  # (3,) in the trunk frame
    joint_origin: np.ndarray  # (4, 3, 3)
    joint_frame: np.ndarray  # (4, 3, 3, 3)
    joint_axis: np.ndarray  # (4, 3, 3)
    link_mass: np.ndarray  # (4, 3)
    link_com: np.ndarray  # (4, 3, 3)
    foot_offset: np.ndarray  # (4, 3) foot centre in the calf frame
    foot_radius: float
    effort_limit: np.ndarray  # (12,) N·m, URDF <limit effort>
    urdf_joint_lower: np.ndarray  # (12,) hardware stops from the URDF
    urdf_joint_upper: np.ndarray  # (12,)

    @property
    def total_mass(self) -> float:
        return float(self.trunk_mass + self.link_mass.sum())


def _merged_link(name: str, links: dict[str, UrdfLink], joints: dict[str, UrdfJoint]) -> UrdfLink:
    """A link plus everything attached to it through fixed joints, in the link's frame."""
    mass = links[name].mass
    weighted = links[name].mass * links[name].com
    for joint in joints.values():
        if joint.parent == name and joint.kind == "fixed":
            child = _merged_link(joint.child, links, joints)
            mass += child.mass
            weighted = weighted + child.mass * (joint.origin + joint.frame @ child.com)
    com = weighted / mass if mass > 0 else np.zeros(3)
    return UrdfLink(mass, com, links[name].sphere_radius)


@functools.lru_cache(maxsize=4)
def load_robot(path: str | None = None) -> RobotDescription:
    """Parse the A1 URDF (default: :func:`~quadmimic.assets.robot.urdf.a1_urdf_path`)."""
    urdf = Path(path) if path else a1_urdf_path()
    links, joints = parse_urdf(urdf)
    if TRUNK_LINK not in links:
        raise URDFError(f"{urdf}: no link named '{TRUNK_LINK}'")
    trunk = _merged_link(TRUNK_LINK, links, joints)
    origin = np.zeros((4, 3, 3))
    frame = np.zeros((4, 3, 3, 3))
    axis = np.zeros((4, 3, 3))
    mass = np.zeros((4, 3))
    com = np.zeros((4, 3, 3))
    foot_offset = np.zeros((4, 3))
    effort, lower, upper = (np.zeros(12) for _ in range(3))
    radius = None
    for leg_index, leg in enumerate(LEGS):
        expected_parent = TRUNK_LINK
        for level, suffix in enumerate(LEG_JOINT_SUFFIXES):
            name = f"{leg}_{suffix}"
            joint = joints.get(name)
            if joint is None or joint.kind not in ("revolute", "continuous"):
                raise URDFError(f"{urdf}: expected a revolute joint named '{name}'")
            if joint.parent != expected_parent:
                raise URDFError(
                    f"{urdf}: joint '{name}' hangs from '{joint.parent}', "
                    f"expected '{expected_parent}'"
                )
            link = _merged_link(joint.child, links, joints)
            origin[leg_index, level] = joint.origin
            frame[leg_index, level] = joint.frame
            axis[leg_index, level] = joint.axis / np.linalg.norm(joint.axis)
            mass[leg_index, level] = link.mass
            com[leg_index, level] = link.com
            flat = leg_index * 3 + level
            effort[flat], lower[flat], upper[flat] = joint.effort, joint.lower, joint.upper
            expected_parent = joint.child
        toe = next(
            (
                j
                for j in joints.values()
                if j.parent == expected_parent and j.child == FOOT_LINKS[leg_index]
            ),
            None,
        )
        if toe is None or toe.kind != "fixed":
            raise URDFError(
                f"{urdf}: '{FOOT_LINKS[leg_index]}' is not fixed to '{expected_parent}'"
            )
        foot_offset[leg_index] = toe.origin
        radius = links[toe.child].sphere_radius
        if radius is None:
            raise URDFError(f"{urdf}: foot link '{toe.child}' has no sphere collision")
    # In field order: the locals are named after the fields they fill.
    return RobotDescription(
        urdf,
        trunk.mass,
        trunk.com,
        origin,
        frame,
        axis,
        mass,
        com,
        foot_offset,
        float(radius),
        effort,
        lower,
        upper,
    )
