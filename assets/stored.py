"""Reading what the suite stored, safely: names that become paths, bounded JSON and ``.npz``.

Everything under the data directory (and every folder a user points a command at) may have
been damaged, truncated or written by someone else. The rules, in one place:

- a name read from a file (a clip's, a manifest entry's, a study's, a run's) becomes a path
  only through :func:`child_path`, which refuses anything but one plain file name
  (:func:`safe_name`), so no name reaches outside its folder;
- a stored file that cannot be read as what it should be raises :class:`DamagedFileError`,
  whose message names the file and what to do; the command line prints it as one line;
- sizes and nesting are checked before the work: :func:`read_bounded` reads at most its
  limit, :func:`read_json` refuses documents nested deeper than :data:`MAX_JSON_DEPTH`, and
  :func:`read_npz` checks every array's declared shape, type and size before reading it.
"""

from __future__ import annotations

import json
import math
import os
import stat
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

MAX_NAME_BYTES = 200
"""A file name's length (bytes, UTF-8): 255 is the usual file-system limit, and a name gets
suffixes (``.npz``, ``.rrd``, a temporary's ``.tmpPID-RANDOM``)."""
MAX_JSON_BYTES = 16 * 2**20
"""Bytes of one stored JSON document (a config, a manifest, an evaluation summary): the
largest written, the paper dataset's manifest, is about 150 kB."""
MAX_JSON_DEPTH = 64
"""Nesting of one JSON document: the deepest the suite writes is 4."""
MAX_NPZ_BYTES = 2**30
"""Uncompressed bytes of one stored ``.npz`` (a clip, a rollout), all arrays together."""


class DamagedFileError(RuntimeError):
    """A stored file is missing a part, truncated, not what it should be, or too large; the
    message names the file and what to do."""


def safe_name(name: object, what: str, where: object = None) -> str:
    """``name`` if it is one plain file name, else :class:`DamagedFileError` naming ``where``.

    Plain: a non-empty string of at most :data:`MAX_NAME_BYTES` bytes, not ``.``/``..``, not
    hidden (leading ``.``: the suite's own temporaries and locks), with no path separator,
    NUL or other control character.
    """
    source = f"{where}: " if where is not None else ""
    if not isinstance(name, str) or not name:
        raise DamagedFileError(f"{source}{what} must be a non-empty string, got {name!r:.60}")
    bad = (
        name.startswith(".")
        or "/" in name
        or "\\" in name
        or any(ord(c) < 32 or ord(c) == 127 for c in name)
        or len(name.encode("utf-8", "surrogatepass")) > MAX_NAME_BYTES
    )
    if bad:
        raise DamagedFileError(
            f"{source}{what} {name!r:.80} is not a plain file name (no '/', '\\\\', leading '.', "
            f"control characters, or more than {MAX_NAME_BYTES} bytes)"
        )
    return name


def child_path(folder: Path, name: object, what: str, where: object = None) -> Path:
    """``folder / name`` for a :func:`safe_name` ``name``: never a path outside ``folder``."""
    return Path(folder) / safe_name(name, what, where)


def read_bounded(path: Path, limit: int, what: str = "file") -> bytes:
    """The bytes of regular file ``path``, refused (:class:`DamagedFileError`) when it is not
    a regular file (``/dev/zero``, a FIFO) or longer than ``limit`` bytes; a missing file
    raises ``FileNotFoundError``."""
    path = Path(path)
    with open(path, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise DamagedFileError(f"{path}: {what} is not a regular file")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise DamagedFileError(f"{path}: {what} is larger than {limit} bytes")
    return data


def json_depth_ok(data: Any, max_depth: int = MAX_JSON_DEPTH) -> bool:
    """Whether ``data`` nests lists and objects at most ``max_depth`` deep (iteratively:
    a deep document must not exhaust the stack of the check itself)."""
    stack = [(data, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, (dict, list)):
            if depth > max_depth:
                return False
            children = item.values() if isinstance(item, dict) else item
            stack.extend((child, depth + 1) for child in children)
    return True


def parse_json(text: str | bytes, where: object, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """``json.loads`` with the failures a damaged document gives as :class:`DamagedFileError`
    naming ``where``: invalid JSON or UTF-8, or nesting deeper than ``max_depth``. (NaN and
    Infinity pass: Python writes them, and the checks of the values say more.)"""
    try:
        data = json.loads(text)
    except RecursionError:
        raise DamagedFileError(f"{where}: JSON nested too deep (limit {max_depth})") from None
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError, a huge or NaN number
        raise DamagedFileError(f"{where}: not valid JSON ({_first_line(exc)})") from None
    if not json_depth_ok(data, max_depth):
        raise DamagedFileError(f"{where}: JSON nested too deep (limit {max_depth})")
    return data


def read_json(
    path: Path,
    what: str = "JSON file",
    *,
    remedy: str = "",
    limit: int = MAX_JSON_BYTES,
    object_only: bool = True,
) -> Any:
    """Stored JSON document ``path`` (an object unless not ``object_only``); damage of any
    kind raises :class:`DamagedFileError` naming the file, ``what`` it is and the ``remedy``.
    A missing file raises ``FileNotFoundError``."""
    tail = f"; {remedy}" if remedy else ""
    try:
        data = parse_json(read_bounded(path, limit, what), path)
    except DamagedFileError as exc:
        raise DamagedFileError(f"{exc}{tail}") from None
    except IsADirectoryError:
        raise DamagedFileError(f"{path}: {what} is a directory{tail}") from None
    if object_only and not isinstance(data, dict):
        raise DamagedFileError(
            f"{path}: {what} must hold a JSON object, got {type(data).__name__}{tail}"
        )
    return data


ShapeCheck = Callable[[str, tuple[int, ...], np.dtype], str | None]


def read_npz(
    path: Path,
    *,
    limit: int = MAX_NPZ_BYTES,
    check: ShapeCheck | None = None,
    error: type[Exception] = DamagedFileError,
    what: str = "readable .npz file",
) -> dict[str, np.ndarray]:
    """The arrays of ``.npz`` file ``path``, each header checked before its data is read.

    Refused with ``error`` naming the file: not a zip of ``.npy`` members, an object
    (pickled) or structured dtype, arrays whose declared sizes (or the zip's uncompressed
    sizes) add up to more than ``limit`` bytes, or a member ``check(name, shape, dtype)``
    returns a complaint about. A missing file raises ``FileNotFoundError``.
    """
    path = Path(path)
    out: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
            declared = sum(m.file_size for m in members)
            if declared > limit:
                raise error(f"{path}: {declared} bytes uncompressed, over the {limit} limit")
            total = 0
            for member in members:
                if not member.filename.endswith(".npy"):
                    raise error(f"{path}: member {member.filename!r} is not a .npy array")
                key = member.filename[:-4]
                with archive.open(member) as f:
                    shape, dtype = _npy_header(f)
                    if dtype.hasobject or dtype.fields is not None:
                        raise error(f"{path}: {key} has dtype {dtype}, not plain numbers")
                    complaint = check(key, shape, dtype) if check is not None else None
                    if complaint:
                        raise error(f"{path}: {complaint}")
                    size = math.prod(shape) * dtype.itemsize
                    total += size
                    if total > limit or size > member.file_size:
                        raise error(
                            f"{path}: {key} declares shape {shape} of {dtype} "
                            f"({size} bytes): over the {limit} limit or beyond its data"
                        )
                    f.seek(0)  # the header again: read_array reads the whole member
                    out[key] = np.lib.format.read_array(f, allow_pickle=False)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, OSError) as exc:
        if isinstance(exc, (error, FileNotFoundError)):
            raise
        raise error(f"{path}: not a {what} ({_first_line(exc)})") from exc
    return out


def _npy_header(f) -> tuple[tuple[int, ...], np.dtype]:
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(f)
    elif version in ((2, 0), (3, 0)):
        shape, _, dtype = np.lib.format.read_array_header_2_0(f)
    else:  # read_magic accepts any version number
        raise ValueError(f"unknown .npy version {version}")
    return tuple(int(n) for n in shape), np.dtype(dtype)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0][:200]
