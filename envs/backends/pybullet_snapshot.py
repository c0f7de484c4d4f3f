"""PyBullet worlds saved and restored whole, for resumes that step exactly as before.

Restoring a robot's positions and velocities is not enough for PyBullet to continue bit for
bit: the solver warm-starts from the contact manifolds of the last step, which only a world
file (``saveBullet`` / ``restoreState(fileName=…)``) carries. A world file is parsed by
Bullet's C++ loader, which trusts its input, so these bytes are never handed to it unless
they carry an HMAC made with the data directory's secret key
(:func:`quadmimic.assets.storage.secret_key`): a snapshot from another data directory, or an
edited one, is ignored and the caller resumes from the generalized state instead.

Layout of a packed snapshot (uint8): 32-byte HMAC-SHA256 of the rest, then per world a
little-endian uint64 length and that many bytes (:meth:`PybulletWorld.snapshot`'s blob, laid
out by :func:`pack_world`).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import tempfile
from dataclasses import dataclass

import numpy as np

from quadmimic.assets.storage import secret_key

_MAC_SIZE = 32
_LENGTH = np.dtype("<u8")
# First word of a world blob, naming its layout. A blob of the older layout (checkpoints from
# before CoM shifts existed) starts with its rebuild count instead, a small number: it is read
# as rebuilds without shifts, which is what they were.
_WORLD_MAGIC = int.from_bytes(b"qmpbwld2", "little")


@dataclass(frozen=True)
class WorldBlob:
    """One world's snapshot, read back (:func:`unpack_world`)."""

    rebuilds: list[tuple[int, tuple[float, ...]]]
    """(env, trunk CoM shift) of every robot rebuilt since the world was built, in order."""
    bodies: np.ndarray
    """(num,) body id of each env's robot."""
    poisoned: np.ndarray
    """(num,) bool: envs whose next step reports a divergence."""
    world: bytes
    """The world file (:func:`save_world`)."""


def pack_world(
    rebuilds: list[tuple[int, tuple[float, ...]]],
    bodies: np.ndarray,
    poisoned: np.ndarray,
    world: bytes,
) -> bytes:
    """A world's snapshot as bytes: int64 magic, rebuild count c, c env ids, the num body ids;
    then c x 3 float64 CoM shifts, num poisoned flags (uint8) and the world file."""
    count = len(rebuilds)
    envs = np.array([k for k, _ in rebuilds], dtype="<i8")
    shifts = np.array([s for _, s in rebuilds], dtype="<f8").reshape(count, 3)
    head = np.concatenate([np.array([_WORLD_MAGIC, count], dtype="<i8"), envs, bodies])
    head = head.astype("<i8")  # no float64 on the way: the magic needs all 63 bits
    return head.tobytes() + shifts.tobytes() + np.asarray(poisoned, np.uint8).tobytes() + world


def unpack_world(blob: bytes, num: int) -> WorldBlob | None:
    """:func:`pack_world`'s parts for a world of ``num`` envs; None for another layout, env
    count or an env id out of range."""
    if len(blob) < 16:
        return None
    magic, count = np.frombuffer(blob, dtype="<i8", count=2).tolist()
    if magic != _WORLD_MAGIC:
        return _unpack_unshifted_world(blob, num)
    ints = 8 * (2 + count + num)
    size = ints + 24 * count + num
    if magic != _WORLD_MAGIC or count < 0 or len(blob) <= size:
        return None
    head = np.frombuffer(blob, dtype="<i8", count=2 + count + num)
    envs, bodies = head[2 : 2 + count], head[2 + count :]
    shifts = np.frombuffer(blob, dtype="<f8", count=3 * count, offset=ints).reshape(count, 3)
    if np.any((envs < 0) | (envs >= num)) or not np.all(np.isfinite(shifts)):
        return None
    poisoned = np.frombuffer(blob, dtype=np.uint8, count=num, offset=ints + 24 * count)
    rebuilds = list(zip(envs.tolist(), map(tuple, shifts.tolist()), strict=True))
    return WorldBlob(rebuilds, bodies.copy(), poisoned.astype(bool), blob[size:])


def _unpack_unshifted_world(blob: bytes, num: int) -> WorldBlob | None:
    """The older layout: int64 rebuild count c, c env ids, the num body ids; num poisoned
    flags (uint8); the world file. Its rebuilds had no CoM shift."""
    count = int(np.frombuffer(blob, dtype="<i8", count=1)[0])
    size = 8 * (1 + count + num) + num if 0 <= count <= len(blob) // 8 else len(blob)
    if len(blob) <= size:
        return None
    head = np.frombuffer(blob, dtype="<i8", count=1 + count + num)
    envs, bodies = head[1 : 1 + count], head[1 + count :]
    if np.any((envs < 0) | (envs >= num)):
        return None
    poisoned = np.frombuffer(blob, dtype=np.uint8, count=num, offset=size - num)
    rebuilds = [(k, (0.0, 0.0, 0.0)) for k in envs.tolist()]
    return WorldBlob(rebuilds, bodies.copy(), poisoned.astype(bool), blob[size:])


def save_world(p, client: int) -> bytes:
    """The world file of physics client ``client`` as bytes."""
    with tempfile.TemporaryDirectory(prefix="quadmimic-bullet-") as tmp:
        path = os.path.join(tmp, "world.bullet")
        p.saveBullet(path, physicsClientId=client)
        with open(path, "rb") as f:
            return f.read()


def restore_world(p, client: int, data: bytes) -> None:
    """Restore what :func:`save_world` returned (only ever with authenticated bytes)."""
    with tempfile.TemporaryDirectory(prefix="quadmimic-bullet-") as tmp:
        path = os.path.join(tmp, "world.bullet")
        with open(path, "wb") as f:
            f.write(data)
        p.restoreState(fileName=path, physicsClientId=client)


def pack(blobs: list[bytes]) -> np.ndarray:
    """Length-prefixed ``blobs`` behind their HMAC, as one uint8 array."""
    body = b"".join(np.array([len(b)], dtype=_LENGTH).tobytes() + b for b in blobs)
    mac = hmac.new(secret_key(), body, hashlib.sha256).digest()
    return np.frombuffer(mac + body, dtype=np.uint8).copy()


def unpack(packed: np.ndarray, count: int) -> list[bytes] | None:
    """The ``count`` blobs of :func:`pack`; None when the array is not one this data directory
    wrote for ``count`` worlds (wrong key, edited, cut, another layout)."""
    packed = np.asarray(packed)
    if packed.dtype != np.uint8 or packed.ndim != 1 or packed.size < _MAC_SIZE:
        return None
    data = packed.tobytes()
    mac, body = data[:_MAC_SIZE], data[_MAC_SIZE:]
    if not hmac.compare_digest(mac, hmac.new(secret_key(), body, hashlib.sha256).digest()):
        return None
    blobs, at = [], 0
    while at < len(body):
        if at + _LENGTH.itemsize > len(body):
            return None
        size = int(np.frombuffer(body, dtype=_LENGTH, count=1, offset=at)[0])
        at += _LENGTH.itemsize
        if size > len(body) - at:
            return None
        blobs.append(body[at : at + size])
        at += size
    return blobs if len(blobs) == count else None
