"""PyBullet worlds saved and restored whole, for resumes that step exactly as before.

Restoring a robot's positions and velocities is not enough for PyBullet to continue bit for
bit: the solver warm-starts from the contact manifolds of the last step, which only a world
file (``saveBullet`` / ``restoreState(fileName=…)``) carries. A world file is parsed by
Bullet's C++ loader, which trusts its input, so these bytes are never handed to it unless
they carry an HMAC made with the data directory's secret key
(:func:`quadmimic.assets.storage.secret_key`): a snapshot from another data directory, or an
edited one, is ignored and the caller resumes from the generalized state instead.

Layout of a packed snapshot (uint8): 32-byte HMAC-SHA256 of the rest, then per world a
little-endian uint64 length and that many bytes (:meth:`PybulletWorld.snapshot`'s blob).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import tempfile

import numpy as np

from quadmimic.assets.storage import secret_key

_MAC_SIZE = 32
_LENGTH = np.dtype("<u8")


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
