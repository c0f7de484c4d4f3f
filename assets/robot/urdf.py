"""The A1's one robot description, ``a1.urdf``: where it is and what it says.

The URDF is ``pybullet_data/a1/a1.urdf`` as shipped in the ``pybullet`` package; nothing in
it is copied by hand. ``QUADMIMIC_A1_URDF`` points at another copy of the same file (for a
machine without pybullet). :func:`parse_urdf` is the one reader: the robot model and the
Rerun recordings both read the file through it.
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadmimic.assets.robot.rotations import rpy_to_matrix

A1_URDF_ENV = "QUADMIMIC_A1_URDF"


class AssetNotFoundError(FileNotFoundError):
    """The robot description could not be located."""


def a1_urdf_path() -> Path:
    """Path of the A1 URDF: ``$QUADMIMIC_A1_URDF`` or the copy inside ``pybullet_data``."""
    override = os.environ.get(A1_URDF_ENV)
    if override:
        path = Path(override).expanduser()
        if not path.is_file():
            raise AssetNotFoundError(f"{A1_URDF_ENV}={override} does not name a file")
        return path
    try:
        # pybullet_data is a data-only package inside the pybullet wheel: importing it does not
        # import the simulator, so the MuJoCo backend can use it without loading PyBullet.
        import pybullet_data
    except ImportError as exc:
        raise AssetNotFoundError(
            "the A1 URDF ships with the 'pybullet' package (pybullet_data/a1/a1.urdf): "
            f"pip install pybullet, or set {A1_URDF_ENV} to a copy of a1.urdf"
        ) from exc
    path = Path(pybullet_data.getDataPath()) / "a1" / "a1.urdf"
    if not path.is_file():
        raise AssetNotFoundError(f"{path} is missing from this pybullet_data installation")
    return path


class URDFError(ValueError):
    """The URDF does not describe a four-legged robot with the A1's joint structure."""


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

    The one URDF reader: the robot model and the Rerun recordings both read through it.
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
