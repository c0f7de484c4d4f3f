"""One reference clip: schema, validation and the versioned on-disk format.

File format (``.npz``, version 1): arrays ``root_pos`` (F, 3) m, ``root_quat`` (F, 4) unit
quaternions wxyz, ``joint_pos`` (F, 12) rad in JOINT_NAMES order, and ``meta``, a UTF-8 JSON
document stored as uint8: ``{"format": "quadmimic-clip", "version": 1, "name", "motion_type",
"fps", "joint_order", "quat_order": "wxyz", "info": {...}}``. Files are written with fixed zip
timestamps, so the same clip always gives the same bytes, and atomically, so an interrupted
write never leaves a half file under the final name.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadmimic.assets.robot.a1 import JOINT_NAMES
from quadmimic.assets.storage import write_atomic
from quadmimic.assets.stored import DamagedFileError, parse_json, read_npz, safe_name
from quadmimic.assets.validation import require_finite_range

CLIP_FORMAT = "quadmimic-clip"
CLIP_FORMAT_VERSION = 1
MOTION_TYPES = (
    "stand",
    "step",
    "pace",
    "trot",
    "gallop",
    "jump",
    "turn_left",
    "turn_right",
    "sit",
    "lie",
    "turn_left_in_place",
    "turn_right_in_place",
    "triangle",
    "star",
    "random_mixed",
    "imported",
)
QUAT_NORM_TOLERANCE = 1e-3
FPS_RANGE = (1.0, 1000.0)
"""Frames per second: below 1 Hz no gait is sampled; above 1 kHz is finer than the physics."""
MIN_FRAMES = 2
"""A clip must move: one frame has no duration and no velocity, so nothing to track."""
MAX_FRAMES = 1_000_000
"""Memory: the motion library keeps every frame with its kinematics (4.6 h at 60 Hz)."""
MAX_ROOT_DISTANCE = 1e4
"""Metres from the origin a root may be: no clip walks 10 km, and float32 observations
lose centimetres beyond it."""
MAX_JOINT_ANGLE = 2 * math.pi
"""rad: an angle beyond a full turn is a unit error (degrees saved as radians)."""
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)
MAX_META_BYTES = 2**20
"""The ``meta`` entry's JSON: a few hundred bytes, an importer's ``info`` a few kB."""
_WIDTHS = {"root_pos": 3, "root_quat": 4, "joint_pos": len(JOINT_NAMES)}


class ClipFormatError(ValueError):
    """A clip (in memory or on disk) is malformed; the message names the source and problem."""


@dataclass(frozen=True, eq=False)
class MotionClip:
    """A kinematic reference for the A1 (the base is the URDF trunk frame)."""

    name: str
    motion_type: str
    fps: float
    root_pos: np.ndarray
    root_quat: np.ndarray
    joint_pos: np.ndarray
    info: Mapping[str, Any] = field(default_factory=dict)
    source: str = "<memory>"

    def __post_init__(self) -> None:
        where = self.source if self.source != "<memory>" else f"clip {self.name!r}"
        root_pos, root_quat, joint_pos = (
            _as_array(where, key, getattr(self, key))
            for key in ("root_pos", "root_quat", "joint_pos")
        )
        _check(
            where, isinstance(self.name, str) and self.name != "", "name must be a non-empty string"
        )
        _check(
            where,
            self.motion_type in MOTION_TYPES,
            f"unknown motion_type {self.motion_type!r} (known: {', '.join(MOTION_TYPES)})",
        )
        _check(where, isinstance(self.info, Mapping), "info must be a JSON object")
        require_finite_range(
            f"{where}: fps", self.fps, *FPS_RANGE, "Hz: 1 Hz to 1 kHz", error=ClipFormatError
        )
        frames = root_pos.shape[0] if root_pos.ndim == 2 else -1
        for key, arr, width in (
            ("root_pos", root_pos, 3),
            ("root_quat", root_quat, 4),
            ("joint_pos", joint_pos, len(JOINT_NAMES)),
        ):
            _check(
                where,
                arr.ndim == 2 and arr.shape[1] == width,
                f"{key} has shape {arr.shape}, expected (frames, {width})",
            )
            _check(
                where,
                arr.shape[0] == frames,
                f"{key} has {arr.shape[0]} frames but root_pos has {frames}",
            )
            bad = ~np.isfinite(arr)
            if bad.any():
                frame = int(np.argwhere(bad)[0, 0])
                raise ClipFormatError(f"{where}: {key} has a non-finite value at frame {frame}")
        _check(
            where,
            MIN_FRAMES <= frames <= MAX_FRAMES,
            f"clip has {max(frames, 0)} frames; a clip needs {MIN_FRAMES} to {MAX_FRAMES} "
            "(one frame has no motion to track)",
        )
        for key, arr, limit, why in (
            ("root_pos", root_pos, MAX_ROOT_DISTANCE, "m from the origin"),
            ("joint_pos", joint_pos, MAX_JOINT_ANGLE, "rad, one turn: degrees saved as radians?"),
        ):
            worst = np.abs(arr).max()
            if worst > limit:
                frame = int(np.argwhere(np.abs(arr) == worst)[0, 0])
                raise ClipFormatError(
                    f"{where}: {key} is {worst:g} at frame {frame}, beyond ±{limit:g} ({why})"
                )
        norms = np.linalg.norm(root_quat, axis=1)
        worst = int(np.argmax(np.abs(norms - 1.0)))
        _check(
            where,
            abs(norms[worst] - 1.0) <= QUAT_NORM_TOLERANCE,
            f"root_quat is not unit at frame {worst} (norm {norms[worst]:.6f})",
        )
        object.__setattr__(self, "root_pos", root_pos)
        object.__setattr__(self, "root_quat", root_quat / norms[:, None])
        object.__setattr__(self, "joint_pos", joint_pos)
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "info", dict(self.info))

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps


def _check(where: str, condition: bool, message: str) -> None:
    if not condition:
        raise ClipFormatError(f"{where}: {message}")


def _as_array(where: str, key: str, value: Any) -> np.ndarray:
    try:
        raw = np.asarray(value)
        # A complex array would silently lose its imaginary part in the float conversion.
        if raw.dtype.kind == "c":
            raise ClipFormatError(f"{where}: {key} has complex values; a clip is real numbers")
        if raw.dtype.kind not in "biuf":
            raise ClipFormatError(f"{where}: {key} has dtype {raw.dtype}, not numbers")
        return np.array(raw, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        if isinstance(exc, ClipFormatError):
            raise
        raise ClipFormatError(f"{where}: {key} is not a numeric array ({exc})") from exc


def save_clip(clip: MotionClip, path: str | os.PathLike) -> Path:
    """Write ``clip`` to ``path`` (``.npz``), byte-for-byte deterministic and atomic."""
    path = Path(path)
    meta = {
        "format": CLIP_FORMAT,
        "version": CLIP_FORMAT_VERSION,
        "name": clip.name,
        "motion_type": clip.motion_type,
        "fps": clip.fps,
        "joint_order": list(JOINT_NAMES),
        "quat_order": "wxyz",
        "info": clip.info,
    }
    arrays = {
        "meta": np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8),
        "root_pos": clip.root_pos,
        "root_quat": clip.root_quat,
        "joint_pos": clip.joint_pos,
    }
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for key, array in arrays.items():
            entry = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_EPOCH)
            entry.compress_type = zipfile.ZIP_DEFLATED
            payload = io.BytesIO()
            np.lib.format.write_array(payload, np.ascontiguousarray(array), allow_pickle=False)
            archive.writestr(entry, payload.getvalue())
    return write_atomic(path, buffer.getvalue())


def _member_complaint(key: str, shape: tuple[int, ...], dtype: np.dtype) -> str | None:
    """What is wrong with a clip member's declared shape (checked before its data is read:
    a small compressed file may declare gigabytes)."""
    if key == "meta":
        if len(shape) != 1 or shape[0] > MAX_META_BYTES:
            return f"'meta' declares shape {shape}; a clip's meta is at most {MAX_META_BYTES} bytes"
        return None
    width = _WIDTHS.get(key)
    if width is None:
        return None if math.prod(shape) <= MAX_FRAMES * 16 else f"{key} declares shape {shape}"
    if len(shape) != 2 or shape[1] != width:
        return f"{key} has shape {shape}, expected (frames, {width})"
    if shape[0] > MAX_FRAMES:
        return f"{key} declares {shape[0]} frames; a clip has at most {MAX_FRAMES}"
    return None


def load_clip(path: str | os.PathLike) -> MotionClip:
    """Read and validate a clip file; any problem raises :class:`ClipFormatError`."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise ClipFormatError(f"{where}: no such file")
    try:
        contents = read_npz(
            path, check=_member_complaint, error=ClipFormatError, what="quadmimic clip file"
        )
    except FileNotFoundError as exc:
        raise ClipFormatError(f"{where}: no such file") from exc
    if "meta" not in contents:
        raise ClipFormatError(f"{where}: missing 'meta' entry (not a quadmimic clip file)")
    try:
        meta = parse_json(contents["meta"].tobytes(), f"{where}: 'meta'")
    except DamagedFileError as exc:
        raise ClipFormatError(str(exc)) from None
    if not isinstance(meta, dict) or meta.get("format") != CLIP_FORMAT:
        raise ClipFormatError(f"{where}: 'meta.format' is not {CLIP_FORMAT!r}")
    if meta.get("version") != CLIP_FORMAT_VERSION:
        raise ClipFormatError(
            f"{where}: unknown clip format version {meta.get('version')!r} "
            f"(this quadmimic reads version {CLIP_FORMAT_VERSION})"
        )
    if meta.get("joint_order") != list(JOINT_NAMES):
        raise ClipFormatError(f"{where}: joint_order differs from {list(JOINT_NAMES)}")
    if meta.get("quat_order") != "wxyz":
        raise ClipFormatError(f"{where}: quat_order must be 'wxyz', got {meta.get('quat_order')!r}")
    # The arrays are entries of the archive, the scalars keys of 'meta'.
    for key in ("root_pos", "root_quat", "joint_pos"):
        if key not in contents:
            raise ClipFormatError(f"{where}: missing {key!r}")
    for key in ("name", "motion_type", "fps"):
        if key not in meta:
            raise ClipFormatError(f"{where}: missing {key!r}")
    # The name becomes file names (recorded rollouts, recordings): one plain name only.
    try:
        safe_name(meta["name"], "clip name", where)
    except DamagedFileError as exc:
        raise ClipFormatError(str(exc)) from None
    return MotionClip(
        name=meta["name"],
        motion_type=meta["motion_type"],
        fps=meta["fps"],
        root_pos=contents["root_pos"],
        root_quat=contents["root_quat"],
        joint_pos=contents["joint_pos"],
        info=meta.get("info", {}),
        source=where,
    )
