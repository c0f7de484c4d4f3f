"""Simulator imports without their native chatter in our output.

PyBullet's C extension writes ``pybullet build time: …`` when it is first imported, and
Warp's native library ``Warp CUDA warning: Could not find or load the NVIDIA CUDA driver…``
when it initialises on a machine without one. Both are written by C code straight to the
process's file descriptors (stderr in the builds here; stdout in other PyBullet builds), which
``sys.stdout`` / ``sys.stderr`` and ``contextlib.redirect_*`` cannot catch. A ``bench``
command's output should be ours alone, so those two calls run inside
:func:`native_output_silenced`, which points fds 1 and 2 at ``/dev/null`` for their duration.

``bench -v`` (``$QUADMIMIC_VERBOSITY`` ≥ 1, which the CLI sets so worker processes inherit it)
lets the chatter through, for debugging an installation.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from types import ModuleType

VERBOSITY_ENV = "QUADMIMIC_VERBOSITY"
"""-1 quiet, 0 normal, 1 or more verbose: set by ``bench -q`` / ``bench -v``."""


def verbosity() -> int:
    """The verbosity ``bench`` was started with (0 when unset or not a number)."""
    try:
        return int(os.environ.get(VERBOSITY_ENV, "0"))
    except ValueError:
        return 0


def _flush_native() -> None:
    # Into a pipe, C's stdout is fully buffered: flush it while it still points at /dev/null,
    # or the banner is written after the restore.
    with contextlib.suppress(Exception):  # no C library to call (an exotic platform)
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def native_output_silenced():
    """Point file descriptors 1 and 2 at ``/dev/null`` inside the block (unless ``bench -v``).

    Only for a native call known to chatter (an import, an initialisation): a Python exception
    raised inside still propagates, with its message, after the descriptors are restored.
    """
    if verbosity() > 0:
        yield
        return
    saved: list[tuple[int, int]] = []
    try:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            for fd in (1, 2):
                with contextlib.suppress(OSError):  # a closed descriptor: nothing to silence
                    saved.append((fd, os.dup(fd)))
                    os.dup2(devnull, fd)
        finally:
            os.close(devnull)
        yield
    finally:
        _flush_native()
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)


def import_pybullet() -> ModuleType:
    """``import pybullet`` without its build-time banner (ImportError as ``import`` gives)."""
    if "pybullet" not in sys.modules:
        with native_output_silenced():
            import pybullet  # noqa: F401
    return sys.modules["pybullet"]
