"""Where quadmimic finds its robot description and keeps its data.

The one robot description is ``pybullet_data/a1/a1.urdf`` as shipped in the ``pybullet``
package; nothing in it is copied by hand. ``QUADMIMIC_A1_URDF`` points at another copy of
the same file (for a machine without pybullet). ``QUADMIMIC_HOME`` is the one data directory
(motion datasets, runs, studies); it defaults to ``~/.quadmimic``.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

A1_URDF_ENV = "QUADMIMIC_A1_URDF"
HOME_ENV = "QUADMIMIC_HOME"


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


def data_home() -> Path:
    """The data directory (``$QUADMIMIC_HOME``, default ``~/.quadmimic``); created on demand."""
    home = Path(os.environ.get(HOME_ENV) or Path.home() / ".quadmimic").expanduser()
    home.mkdir(parents=True, exist_ok=True)
    return home


def motions_dir() -> Path:
    path = data_home() / "motions"
    path.mkdir(parents=True, exist_ok=True)
    return path


def runs_dir() -> Path:
    path = data_home() / "runs"
    path.mkdir(parents=True, exist_ok=True)
    return path


@contextlib.contextmanager
def file_lock(path: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``path`` (created if needed) for the ``with`` block.

    One process at a time per dataset build or run directory: others wait, then find the
    work done. A lock held by a killed process is released by the kernel.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
