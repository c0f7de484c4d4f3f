"""A trunk centre-of-mass offset in PyBullet: the robot loaded from a URDF with its CoM moved.

PyBullet cannot move a link's inertial frame once a body exists (``changeDynamics`` has no
such argument), so an env whose ``EnvParams.com_offset`` changes gets its robot rebuilt
(:meth:`~quadmimic.envs.backends.pybullet_backend.PybulletWorld.set_env_params`) from a variant
of the URDF whose base link's ``<inertial><origin xyz>`` is moved. Everything else of the
variant is the URDF's text; a zero shift loads the URDF itself, so the nominal robot is the
one it always was.

What "the same offset" means on both backends: MuJoCo moves the trunk *body*'s inertial frame
(``body_ipos``, in the trunk frame), and its trunk body is the trunk link merged with the
links welded to it (``imu_link``, 1 g at the link origin). PyBullet keeps those links apart,
so the base link's own centre of mass moves by the offset times (trunk + welded mass) / trunk
mass (:func:`trunk_shift`): then the centre of mass of the trunk with its welded links, and so
the robot's, is where MuJoCo puts it. A URDF ``<origin xyz>`` is in the link frame whatever
its ``rpy``, so the shift is in the trunk frame as MuJoCo's ``body_ipos`` is; mass and
inertia about the centre of mass are the URDF's.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator

import numpy as np

_XYZ = "@quadmimic-trunk-com@"  # where a variant's base inertial xyz goes (no URDF has it)


def trunk_shift(offset: np.ndarray, trunk_mass: float, welded_mass: float) -> np.ndarray:
    """Shift (3,) of the base link's centre of mass (link frame) that moves the centre of mass
    of the trunk and the links welded to it by ``offset``; exact zeros for a zero offset."""
    offset = np.asarray(offset, dtype=np.float64)
    if not np.any(offset):
        return np.zeros(3)
    return offset * ((trunk_mass + welded_mass) / trunk_mass)


class TrunkVariants:
    """URDF files of one robot with its base link's centre of mass moved, written on demand.

    The URDF is parsed once, at the first non-zero shift; :meth:`path` writes a variant into
    a temporary directory that is deleted as soon as the caller has loaded it. Relative mesh
    paths are made absolute, since the variant does not sit beside the meshes (PyBullet
    refuses a URDF whose meshes it cannot find, even with visual shapes ignored).
    """

    def __init__(self, urdf: str):
        self.urdf = urdf
        self._text: str | None = None  # the variants' text, made at the first shift

    def _parse(self) -> None:
        tree = ET.parse(self.urdf)
        root = tree.getroot()
        children = {j.find("child").get("link") for j in root.findall("joint")}
        bases = [link for link in root.findall("link") if link.get("name") not in children]
        if len(bases) != 1:
            raise ValueError(f"{self.urdf}: expected one base link, found {len(bases)}")
        inertial = bases[0].find("inertial")
        if inertial is None:
            raise ValueError(f"{self.urdf}: the base link has no <inertial>")
        origin = inertial.find("origin")
        if origin is None:
            origin = ET.SubElement(inertial, "origin")
        self._xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
        origin.set("xyz", _XYZ)
        folder = os.path.dirname(os.path.abspath(self.urdf))
        for mesh in root.iter("mesh"):
            name = mesh.get("filename", "")
            if name and "://" not in name and not os.path.isabs(name):
                mesh.set("filename", os.path.join(folder, name))
        # Serialised once: a variant is this text with its xyz filled in.
        self._text = ET.tostring(root, encoding="unicode")

    @contextlib.contextmanager
    def path(self, shift: np.ndarray) -> Iterator[str]:
        """A URDF whose base inertial origin is the URDF's plus ``shift`` (link frame, m); the
        URDF itself for a zero shift. The file exists only inside the ``with`` block."""
        shift = np.asarray(shift, dtype=np.float64)
        if not np.any(shift):
            yield self.urdf
            return
        if self._text is None:
            self._parse()
        # repr round-trips: PyBullet reads back exactly the float64 written.
        xyz = " ".join(repr(float(v)) for v in self._xyz + shift)
        with tempfile.TemporaryDirectory(prefix="quadmimic-urdf-") as tmp:
            path = os.path.join(tmp, os.path.basename(self.urdf))
            with open(path, "w", encoding="utf-8") as f:
                f.write(self._text.replace(_XYZ, xyz, 1))
            yield path
