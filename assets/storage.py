"""Where quadmimic keeps its data, and how every file in it is written and locked.

``QUADMIMIC_HOME`` is the one data directory (motion datasets, runs, studies); it defaults to
``~/.quadmimic``. Every writer goes through :func:`write_atomic` (or :func:`atomic_target`
for libraries that write a file themselves): the data goes to a temporary file beside the
target, created exclusively under a random name (``.NAME.tmpPID-RANDOM``: a name nobody can
plant a link at in advance) and never through a symbolic link, is flushed to disk and renamed
over the target. A reader therefore sees the old file or the new one, never half of one, and a
killed writer leaves only a ``.NAME.tmp*`` file behind. A target that is itself a symbolic link
is refused: the rename would replace the link, but whoever planted it meant a write elsewhere.
:func:`file_lock` serialises whole jobs (a dataset build, a run directory, a queue claim); it
opens its lock file without truncating it and without following a link.

A data directory that cannot be written (a read-only mount) is still returned by
:func:`data_home` when it can be read, so that commands which only read work; the first write
then fails naming its file.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import secrets
import stat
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
# Flags of every open that creates or locks a file: never through a symbolic link.
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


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
        if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS) and _readable_dir(home):
            # A read-only data directory still serves the commands that only read (list,
            # info, report -o elsewhere); a write into it fails naming its file.
            return home
        what = "is not a directory" if home.exists() and not home.is_dir() else "is not usable"
        raise DataDirError(
            f"data directory {home} ({HOME_ENV}) {what}: {exc.strerror or exc}; "
            f"set {HOME_ENV} to a writable directory"
        ) from exc
    _usable.add(home)
    return home


def _readable_dir(path: Path) -> bool:
    return path.is_dir() and os.access(path, os.R_OK | os.X_OK)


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
    once under a lock.

    Raises :class:`DataDirError` when it exists but cannot be trusted: unreadable, not a
    regular file of this user (a link, a device), readable or writable by others (anyone
    could have read or planted it), not 32 bytes, or all one byte (a planted constant).
    """
    path = data_home() / SECRET_KEY
    if not os.path.lexists(path):
        with file_lock(data_home() / ".locks" / f"{SECRET_KEY}.lock"):
            if not os.path.lexists(path):
                with atomic_target(path) as tmp:
                    fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC | _NOFOLLOW)
                    with os.fdopen(fd, "wb") as f:
                        os.fchmod(f.fileno(), 0o600)
                        f.write(os.urandom(32))
    remedy = "remove it to make a new one (runs' engine snapshots made with it are refused)"
    try:
        fd = os.open(path, os.O_RDONLY | _NOFOLLOW)
    except OSError as exc:
        what = "is a symbolic link" if exc.errno == errno.ELOOP else "is not readable"
        raise DataDirError(f"{path} {what}: {exc.strerror or exc}; {remedy}") from exc
    with os.fdopen(fd, "rb") as f:
        info = os.fstat(f.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise DataDirError(f"{path} is not a regular file; {remedy}")
        if info.st_mode & 0o077:
            raise DataDirError(
                f"{path} has mode {stat.S_IMODE(info.st_mode):04o}: others may read or write "
                f"the key; {remedy}"
            )
        if hasattr(os, "getuid") and info.st_uid != os.getuid():
            raise DataDirError(f"{path} belongs to another user (uid {info.st_uid}); {remedy}")
        key = f.read(33)
    if len(key) != 32:
        raise DataDirError(f"{path} is not a 32-byte key; {remedy}")
    if len(set(key)) == 1:
        raise DataDirError(f"{path} holds one byte repeated, not a random key; {remedy}")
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
    """A fresh temporary name for ``path``: ``.NAME.tmpPID-RANDOM`` beside it (the pid says
    whose it was, the random part makes it unguessable)."""
    return path.with_name(f".{path.name}.tmp{os.getpid()}-{secrets.token_hex(8)}")


@contextlib.contextmanager
def naming(path: str | os.PathLike) -> Iterator[None]:
    """Re-raise an ``OSError`` that names no file (a write on a full disk, a flush) as one
    naming ``path``: the command line's one-line error then says where."""
    try:
        yield
    except OSError as exc:
        if exc.filename is not None:
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc


def refuse_link(path: Path) -> None:
    """Raise ``OSError(ELOOP)`` naming ``path`` when it is a symbolic link: a file the suite
    writes is never a link (one planted there would aim the write elsewhere)."""
    if path.is_symlink():
        raise OSError(
            errno.ELOOP,
            "is a symbolic link; the suite never writes through one (remove it)",
            str(path),
        )


def _create_temporary(path: Path) -> Path:
    """Create ``path``'s temporary file exclusively (O_EXCL: never an existing file or a
    link); returns its name, empty."""
    for _ in range(16):
        tmp = temporary_name(path)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(path))


@contextlib.contextmanager
def atomic_target(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path to write ``path``'s new contents to; renamed into place on success.

    The temporary file exists (empty) when the block starts: write it by name. On an
    exception it is removed and ``path`` is left as it was. A ``path`` that is a symbolic
    link raises ``OSError`` before anything is written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    refuse_link(path)
    if path.is_dir():  # said of the target, not of the temporary the rename would name
        raise IsADirectoryError(errno.EISDIR, "Is a directory", str(path))
    tmp = _create_temporary(path)
    try:
        with naming(path):
            yield tmp
            fd = os.open(tmp, os.O_RDONLY | _NOFOLLOW)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            refuse_link(path)  # planted while the data was written
            os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_atomic(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text is UTF-8) to ``path`` atomically and durably; returns the path."""
    path = Path(path)
    with atomic_target(path) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC | _NOFOLLOW)
        with os.fdopen(fd, "wb") as f:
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
    try:
        # No O_TRUNC and no link followed: a lock file is never written, and one planted as a
        # link to a user's file must not empty it.
        fd = os.open(path, os.O_RDWR | os.O_CREAT | _NOFOLLOW, 0o666)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise OSError(
                errno.ELOOP, "lock file is a symbolic link (remove it)", str(path)
            ) from exc
        raise
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
