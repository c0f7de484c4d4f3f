"""Where quadmimic keeps its data, and how every file in it is written and locked.

``QUADMIMIC_HOME`` is the one data directory (motion datasets, runs, studies); it defaults to
``~/.quadmimic``. Every writer goes through :func:`write_atomic` (or :func:`atomic_target`
for libraries that write a file themselves): the data goes to a temporary file beside the
target, named with the writer's pid so two processes never share one, is flushed to disk and
renamed over the target. A reader therefore sees the old file or the new one, never half of
one, and a killed writer leaves only a ``.NAME.tmpPID`` file behind. :func:`file_lock`
serialises whole jobs (a dataset build, a run directory, a queue claim).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path

HOME_ENV = "QUADMIMIC_HOME"
# The data directory's identity: a random UUID written once. Machines that share one grid
# must see the same data directory (the registry holds cell keys, the runs live here); the
# registering command records this id in the registry and workers compare theirs with it.
DATA_DIR_ID = "data_dir_id"
# A random key, readable by its owner only, that authenticates engine snapshots the runs of
# this data directory write (PyBullet's world files are parsed by C++ that trusts its input).
SECRET_KEY = "secret_key"

# Directories already found usable by this process: the write probe runs once per path.
_usable: set[Path] = set()


class DataDirError(RuntimeError):
    """The data directory cannot be used (not a directory, not writable), or is not the one a
    shared grid or sweep was registered with."""


class StorageURLError(RuntimeError):
    """The job queue's ``--storage`` URL cannot be parsed, names no installed database driver,
    or its database cannot be opened or reached (raised by ``quadmimic.experiments.queue``;
    defined here so the command line can name it without importing optuna)."""


def data_home() -> Path:
    """The data directory (``$QUADMIMIC_HOME``, default ``~/.quadmimic``); created on demand.

    Raises :class:`DataDirError` naming the directory when it is a file, cannot be created or
    cannot be written (a read-only mount, ``/sys``): checked here, once, rather than as a
    traceback from whichever write comes first.
    """
    home = Path(os.environ.get(HOME_ENV) or Path.home() / ".quadmimic").expanduser()
    try:
        home.mkdir(parents=True, exist_ok=True)  # each time: a test or a user may remove it
        if home not in _usable:
            # Root passes every permission check, and some file systems refuse only the
            # write itself (sysfs): so the probe writes a file instead of asking os.access.
            with tempfile.TemporaryFile(dir=home):
                pass
    except OSError as exc:
        what = "is not a directory" if home.exists() and not home.is_dir() else "is not usable"
        raise DataDirError(
            f"data directory {home} ({HOME_ENV}) {what}: {exc.strerror or exc}; "
            f"set {HOME_ENV} to a writable directory"
        ) from exc
    _usable.add(home)
    return home


def data_dir_id(create: bool = False) -> str | None:
    """The data directory's identity (:data:`DATA_DIR_ID`); None if it has none yet, unless
    ``create``: then a random one is written, once (under a lock, so concurrent creators
    agree)."""
    path = data_home() / DATA_DIR_ID
    if not path.exists() and create:
        with file_lock(data_home() / ".locks" / f"{DATA_DIR_ID}.lock"):
            if not path.exists():
                write_atomic(path, f"{uuid.uuid4()}\n")
    try:
        return path.read_text().strip() or None
    except FileNotFoundError:
        return None


def secret_key() -> bytes:
    """This data directory's secret (:data:`SECRET_KEY`, 32 random bytes, mode 0600), written
    once under a lock. Raises :class:`DataDirError` when it exists but cannot be read."""
    path = data_home() / SECRET_KEY
    if not path.exists():
        with file_lock(data_home() / ".locks" / f"{SECRET_KEY}.lock"):
            if not path.exists():
                with atomic_target(path) as tmp:
                    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
                    with os.fdopen(fd, "wb") as f:
                        os.fchmod(f.fileno(), 0o600)  # a stale temporary may have others
                        f.write(os.urandom(32))
    try:
        key = path.read_bytes()
    except OSError as exc:
        raise DataDirError(f"{path} is not readable: {exc.strerror or exc}") from exc
    if len(key) != 32:
        raise DataDirError(f"{path} is not a 32-byte key; remove it to make a new one")
    return key


def motions_dir() -> Path:
    path = data_home() / "motions"
    path.mkdir(parents=True, exist_ok=True)
    return path


def runs_dir() -> Path:
    path = data_home() / "runs"
    path.mkdir(parents=True, exist_ok=True)
    return path


def temporary_name(path: Path) -> Path:
    """The temporary file of ``path`` for this process: ``.NAME.tmpPID`` beside it."""
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


@contextlib.contextmanager
def atomic_target(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path to write ``path``'s new contents to; renamed into place on success.

    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text is UTF-8) to ``path`` atomically and durably; returns the path."""
    path = Path(path)
    with atomic_target(path) as tmp, open(tmp, "wb") as f:
        f.write(data.encode() if isinstance(data, str) else data)
    return path


@contextlib.contextmanager
def file_lock(path: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``path`` (created if needed) for the ``with`` block.

    One process at a time per dataset build, run directory or queue claim: others wait, then
    find the work done. A lock held by a killed process is released by the kernel.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
