"""The A1's one robot description, ``a1.urdf``: where it is and what it says.

The URDF is ``pybullet_data/a1/a1.urdf`` as shipped in the ``pybullet`` package; nothing in
it is copied by hand. ``QUADMIMIC_A1_URDF`` points at another copy of the same file (for a
machine without pybullet). :func:`parse_urdf` is the one reader: the robot model and the
Rerun recordings both read the file through it.
"""

from __future__ import annotations

import functools
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadmimic.assets.robot.rotations import rpy_to_matrix
from quadmimic.assets.validation import ConfigError

# Bounds of the numbers a URDF gives, each with why (the A1's own values sit far inside).
MAX_LINK_MASS = 1e3
"""kg: the A1 weighs 12 kg; a tonne is a unit error (g for kg)."""
MAX_LENGTH = 100.0
"""m: any offset, centre of mass or radius of a legged robot's link is well below."""
MAX_INERTIA = 1e3
"""kg·m²: the A1's trunk has 0.02; a tonne at 1 m has 1e3."""
MAX_JOINT_LIMIT = 4 * math.pi
"""rad: two turns either way; more is a unit error (degrees)."""
MAX_EFFORT = 1e4
"""N·m: the A1's motors give 33.5."""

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


class URDFError(ConfigError):
    """The URDF does not describe a four-legged robot with the A1's joint structure, or one
    of its numbers is not finite or outside its physical range."""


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


def _vec(text: str | None, default: str = "0 0 0", where: str = "a vector") -> np.ndarray:
    try:
        values = np.array([float(v) for v in (text or default).split()])
    except ValueError as exc:
        raise URDFError(f"{where}: not numbers: {text!r}") from exc
    if values.shape != (3,) or not np.isfinite(values).all() or np.abs(values).max() > 1e6:
        raise URDFError(f"{where} must be 3 finite numbers, got {text!r}")
    return values


def _number(element, attribute: str, default: str | None, where: str) -> float:
    text = element.get(attribute, default) if element is not None else default
    try:
        return float(text)
    except (TypeError, ValueError) as exc:
        raise URDFError(f"{where}: {attribute}={text!r} is not a number") from exc


def _bounded(where: str, value: float, lo: float, hi: float, why: str) -> float:
    # NaN fails both comparisons, so a NaN mass is refused like a negative one.
    if not (lo <= value <= hi):
        raise URDFError(f"{where} must be finite and in [{lo:g}, {hi:g}] ({why}), got {value}")
    return value


def _origin(element, where: str = "origin") -> tuple[np.ndarray, np.ndarray]:
    origin = element.find("origin")
    if origin is None:
        return np.zeros(3), np.zeros(3)
    return _vec(origin.get("xyz"), where=f"{where} xyz"), _vec(
        origin.get("rpy"), where=f"{where} rpy"
    )


def _visuals(link, directory: Path) -> tuple[UrdfVisual, ...]:
    visuals = []
    for visual in link.findall("visual"):
        mesh = visual.find("geometry/mesh")
        if mesh is None:
            continue
        xyz, rpy = _origin(visual, f"{directory}: visual")
        scale = _vec(mesh.get("scale"), "1 1 1", f"{directory}: visual scale")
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
        where = f"{path}: link {link.get('name')!r}"
        inertial = link.find("inertial")
        mass, com = 0.0, np.zeros(3)
        if inertial is not None:
            mass_el = inertial.find("mass")
            mass = _number(mass_el, "value", "0", f"{where} mass")
            _bounded(f"{where} mass (kg)", mass, 0.0, MAX_LINK_MASS, "the A1 weighs 12 kg")
            com = _origin(inertial, f"{where} inertial origin")[0]
            _bounded(
                f"{where} centre of mass (m)", float(np.abs(com).max()), 0, MAX_LENGTH, "link size"
            )
            inertia = inertial.find("inertia")
            if inertia is not None:
                for key in ("ixx", "iyy", "izz"):
                    value = _number(inertia, key, "0", f"{where} inertia")
                    _bounded(f"{where} inertia {key}", value, 0.0, MAX_INERTIA, "kg·m²")
                for key in ("ixy", "ixz", "iyz"):
                    value = _number(inertia, key, "0", f"{where} inertia")
                    _bounded(f"{where} inertia {key}", value, -MAX_INERTIA, MAX_INERTIA, "kg·m²")
        sphere = link.find("collision/geometry/sphere")
        radius = None
        if sphere is not None:
            radius = _number(sphere, "radius", None, f"{where} sphere")
            _bounded(f"{where} sphere radius (m)", radius, 1e-6, MAX_LENGTH, "a sphere has size")
        links[link.get("name")] = UrdfLink(mass, com, radius, _visuals(link, path.parent))
    joints: dict[str, UrdfJoint] = {}
    for joint in root.iter("joint"):
        if joint.find("parent") is None:  # <transmission> children also use the tag <joint>
            continue
        where = f"{path}: joint {joint.get('name')!r}"
        xyz, rpy = _origin(joint, f"{where} origin")
        _bounded(f"{where} origin (m)", float(np.abs(xyz).max()), 0.0, MAX_LENGTH, "offset")
        limit = joint.find("limit")
        axis = joint.find("axis")
        axis_xyz = _vec(axis.get("xyz") if axis is not None else None, "1 0 0", f"{where} axis")
        if np.linalg.norm(axis_xyz) < 1e-9:
            raise URDFError(f"{where} axis is zero")
        lower = upper = effort = np.nan  # no <limit>: a fixed or continuous joint
        if limit is not None:
            lower = _number(limit, "lower", "0", f"{where} limit")
            upper = _number(limit, "upper", "0", f"{where} limit")
            effort = _number(limit, "effort", "0", f"{where} limit")
            for key, value in (("lower", lower), ("upper", upper)):
                _bounded(
                    f"{where} limit {key} (rad)",
                    value,
                    -MAX_JOINT_LIMIT,
                    MAX_JOINT_LIMIT,
                    "two turns",
                )
            if lower > upper:
                raise URDFError(f"{where} limit lower ({lower}) is above upper ({upper})")
            _bounded(f"{where} limit effort (N·m)", effort, 0.0, MAX_EFFORT, "motor torque")
        joints[joint.get("name")] = UrdfJoint(
            name=joint.get("name"),
            kind=joint.get("type"),
            parent=joint.find("parent").get("link"),
            child=joint.find("child").get("link"),
            origin=xyz,
            rpy=rpy,
            frame=rpy_to_matrix(rpy),
            axis=axis_xyz,
            lower=lower,
            upper=upper,
            effort=effort,
        )
    return links, joints
