"""The Unitree A1 as the task sees it, read from the one URDF.

Joint order is FR, FL, RR, RL x (hip, thigh, calf). Masses, centres of mass, joint origins
and axes, torque limits and the foot radius all come from ``a1.urdf``; links attached by
fixed joints (imu, shoulder caps, toes) are merged into their moving parent, as MuJoCo's
compiler does, so the kinematics here and in every simulator describe the same bodies.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadmimic.assets import a1_urdf_path
from quadmimic.envs.rotations import rpy_to_matrix

LEGS = ("FR", "FL", "RR", "RL")
LEG_JOINT_SUFFIXES = ("hip_joint", "upper_joint", "lower_joint")
JOINT_NAMES = tuple(f"{leg}_{suffix}" for leg in LEGS for suffix in LEG_JOINT_SUFFIXES)
TRUNK_LINK = "trunk"
FOOT_LINKS = tuple(f"{leg}_toe" for leg in LEGS)
NUM_JOINTS = 12

# Paper, Sec. III-B "Action Space".
NOMINAL_POSE = np.array([-0.01, 0.75, -1.5, 0.01, 0.75, -1.5, -0.01, 0.75, -1.5, 0.01, 0.75, -1.5])
JOINT_LOWER = np.tile([-0.5, -0.1, -2.1], 4)
JOINT_UPPER = np.tile([0.5, 1.5, -0.5], 4)


class URDFError(ValueError):
    """The URDF does not describe a four-legged robot with the A1's joint structure."""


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


@dataclass(frozen=True)
class UrdfVisual:
    """A mesh visual of a link: file, origin in the link frame, scale."""

    mesh: Path
    xyz: np.ndarray
    rpy: np.ndarray
    scale: np.ndarray


@dataclass(frozen=True)
class UrdfLink:
    mass: float
    com: np.ndarray  # (3,) in the link frame
    sphere_radius: float | None  # of its sphere collision, if it has one
    visuals: tuple[UrdfVisual, ...] = ()  # mesh visuals only: boxes and spheres are skipped


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray  # (3,) in the parent link frame
    rpy: np.ndarray  # (3,) URDF roll-pitch-yaw of the joint frame
    frame: np.ndarray  # (3, 3) the same rotation as a matrix
    axis: np.ndarray  # (3,) in the joint frame
    lower: float
    upper: float
    effort: float


def _vec(text: str | None, default: str = "0 0 0") -> np.ndarray:
    return np.array([float(v) for v in (text or default).split()])


def _origin(element) -> tuple[np.ndarray, np.ndarray]:
    origin = element.find("origin")
    if origin is None:
        return np.zeros(3), np.zeros(3)
    return _vec(origin.get("xyz")), _vec(origin.get("rpy"))


def _visuals(link, directory: Path) -> tuple[UrdfVisual, ...]:
    visuals = []
    for visual in link.findall("visual"):
        mesh = visual.find("geometry/mesh")
        if mesh is None:
            continue
        xyz, rpy = _origin(visual)
        scale = _vec(mesh.get("scale"), "1 1 1")
        visuals.append(UrdfVisual(directory / mesh.get("filename"), xyz, rpy, scale))
    return tuple(visuals)


@functools.lru_cache(maxsize=4)
def parse_urdf(path: Path) -> tuple[dict[str, UrdfLink], dict[str, UrdfJoint]]:
    """Links and joints of a URDF as written (fixed links not merged); URDFError if not XML.

    The one URDF reader: :func:`load_robot` and the Rerun recordings both read through it.
    Callers must not mutate the arrays (the result is cached).
    """
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise URDFError(f"{path}: not valid XML ({exc})") from exc
    links: dict[str, UrdfLink] = {}
    for link in root.iter("link"):
        inertial = link.find("inertial")
        mass, com = 0.0, np.zeros(3)
        if inertial is not None:
            mass_el = inertial.find("mass")
            mass = float(mass_el.get("value", 0.0)) if mass_el is not None else 0.0
            com = _origin(inertial)[0]
        sphere = link.find("collision/geometry/sphere")
        radius = float(sphere.get("radius")) if sphere is not None else None
        links[link.get("name")] = UrdfLink(mass, com, radius, _visuals(link, path.parent))
    joints: dict[str, UrdfJoint] = {}
    for joint in root.iter("joint"):
        if joint.find("parent") is None:  # <transmission> children also use the tag <joint>
            continue
        xyz, rpy = _origin(joint)
        limit = joint.find("limit")
        axis = joint.find("axis")
        joints[joint.get("name")] = UrdfJoint(
            name=joint.get("name"),
            kind=joint.get("type"),
            parent=joint.find("parent").get("link"),
            child=joint.find("child").get("link"),
            origin=xyz,
            rpy=rpy,
            frame=rpy_to_matrix(rpy),
            axis=_vec(axis.get("xyz") if axis is not None else None, "1 0 0"),
            lower=float(limit.get("lower", "nan")) if limit is not None else np.nan,
            upper=float(limit.get("upper", "nan")) if limit is not None else np.nan,
            effort=float(limit.get("effort", "nan")) if limit is not None else np.nan,
        )
    return links, joints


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
    """Parse the A1 URDF (default: :func:`quadmimic.assets.a1_urdf_path`)."""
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
    return RobotDescription(
        urdf_path=urdf,
        trunk_mass=trunk.mass,
        trunk_com=trunk.com,
        joint_origin=origin,
        joint_frame=frame,
        joint_axis=axis,
        link_mass=mass,
        link_com=com,
        foot_offset=foot_offset,
        foot_radius=float(radius),
        effort_limit=effort,
        urdf_joint_lower=lower,
        urdf_joint_upper=upper,
    )
