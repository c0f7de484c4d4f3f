"""Fuzzing the clip format: any input either is a valid clip or raises ClipFormatError.

Random shapes, dtypes (complex and text included), values (NaN, inf, huge), fps, names,
motion types and ``info`` go into :class:`MotionClip` and, written as a clip file, into
:func:`load_clip`; random bytes go into :func:`load_clip` as well. Nothing may raise another
exception or hang (each example has a deadline). Derandomized, so CI sees the same cases.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from quadmimic.assets.motions.builtin import trot_clip
from quadmimic.assets.motions.clip import (
    MOTION_TYPES,
    QUAT_NORM_TOLERANCE,
    ClipFormatError,
    MotionClip,
    load_clip,
)

FUZZ = settings(
    max_examples=80,
    deadline=2000,  # ms: a hang fails the example instead of the suite
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

_FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-2.0, 2.0),
    st.sampled_from([0.0, 1.0, -1.0, 1e30, -1e308, 1e-300]),
)
_DTYPES = st.sampled_from(["float64", "float32", "int64", "int8", "bool", "complex128", "<U3"])


@st.composite
def _array(draw, frames: int, width: int) -> np.ndarray:
    # Mostly the expected shape, sometimes another one.
    if draw(st.booleans()):
        shape = (frames, width)
    else:
        shape = tuple(draw(st.lists(st.integers(0, 5), min_size=0, max_size=3)))
    size = int(np.prod(shape)) if shape else 1
    values = draw(st.lists(_FLOATS, min_size=size, max_size=size))
    array = np.array(values, dtype=np.float64).reshape(shape) if shape else np.float64(values[0])
    dtype = draw(_DTYPES)
    with np.errstate(all="ignore"):
        try:
            return np.asarray(array).astype(dtype)
        except (ValueError, OverflowError):
            return np.asarray(array)


def _unit_quats(frames: int) -> np.ndarray:
    quat = np.zeros((frames, 4))
    quat[:, 0] = 1.0
    return quat


_TROT = trot_clip(duration=0.1)


@st.composite
def _near_valid_fields(draw) -> dict:
    """A few frames of a real trot, with at most one value replaced and a random fps."""
    frames = draw(st.integers(1, _TROT.num_frames))
    fields = {
        "name": "trot",
        "motion_type": "trot",
        "fps": draw(
            st.one_of(
                st.sampled_from([60.0, 30.0, 1.0, 1000.0]),
                st.sampled_from([60, 1e-300, 0.5, 1e4]),
                _FLOATS,
                st.integers(-(10**400), 10**400),
            )
        ),
        "root_pos": _TROT.root_pos[:frames].copy(),
        "root_quat": _TROT.root_quat[:frames].copy(),
        "joint_pos": _TROT.joint_pos[:frames].copy(),
        "info": {},
    }
    if draw(st.integers(0, 2)) == 0:
        key = draw(st.sampled_from(["root_pos", "root_quat", "joint_pos"]))
        array = fields[key]
        row = draw(st.integers(0, array.shape[0] - 1))
        column = draw(st.integers(0, array.shape[1] - 1))
        array[row, column] = draw(_FLOATS)
    return fields


@st.composite
def _random_fields(draw) -> dict:
    frames = draw(st.integers(0, 6))
    fields = {
        "name": draw(st.one_of(st.text(max_size=8), st.just("clip"), st.integers())),
        "motion_type": draw(st.one_of(st.sampled_from(MOTION_TYPES), st.text(max_size=6))),
        "fps": draw(
            st.one_of(
                _FLOATS,
                st.integers(-(10**400), 10**400),
                st.sampled_from([60, 1, 1000, 1e-300, True, None, "60"]),
            )
        ),
        "root_pos": draw(_array(frames, 3)),
        "root_quat": draw(st.one_of(_array(frames, 4), st.just(_unit_quats(frames)))),
        "joint_pos": draw(_array(frames, 12)),
        "info": draw(st.one_of(st.just({}), st.dictionaries(st.text(max_size=3), st.integers()))),
    }
    return fields


def _clip_fields() -> st.SearchStrategy[dict]:
    return st.one_of(_near_valid_fields(), _random_fields())


def _assert_valid(clip: MotionClip) -> None:
    event("valid clip")
    assert clip.num_frames >= 2
    assert 1.0 <= clip.fps <= 1000.0 and math.isfinite(clip.duration)
    for array in (clip.root_pos, clip.root_quat, clip.joint_pos):
        assert array.dtype == np.float64 and np.isfinite(array).all()
    norms = np.linalg.norm(clip.root_quat, axis=1)
    assert np.all(np.abs(norms - 1.0) <= QUAT_NORM_TOLERANCE)


@FUZZ
@given(_clip_fields())
def test_motion_clip_is_valid_or_a_clip_error(fields):
    try:
        clip = MotionClip(**fields)
    except ClipFormatError:
        return
    _assert_valid(clip)


def _write(path: Path, fields: dict, meta_extra: dict) -> None:
    meta = {
        "format": "quadmimic-clip",
        "version": 1,
        "joint_order": None,
        "quat_order": "wxyz",
        **{k: fields[k] for k in ("name", "motion_type", "fps", "info")},
        **meta_extra,
    }
    from quadmimic.assets.robot.a1 import JOINT_NAMES

    if meta["joint_order"] is None:
        meta["joint_order"] = list(JOINT_NAMES)
    # Huge ints and NaN survive JSON the way a hand-written file would carry them.
    text = json.dumps(meta, default=str)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        members = {"meta": np.frombuffer(text.encode(), dtype=np.uint8)}
        members |= {k: fields[k] for k in ("root_pos", "root_quat", "joint_pos")}
        for key, array in members.items():
            payload = io.BytesIO()
            np.lib.format.write_array(payload, np.asarray(array), allow_pickle=False)
            archive.writestr(f"{key}.npy", payload.getvalue())
    path.write_bytes(buffer.getvalue())


@FUZZ
@given(
    _clip_fields(),
    st.dictionaries(
        st.sampled_from(["format", "version", "joint_order", "quat_order", "name"]),
        st.one_of(st.none(), st.integers(), st.text(max_size=4), st.lists(st.integers())),
        max_size=2,
    ),
)
def test_clip_files_load_or_raise_a_clip_error(tmp_path, fields, meta_extra):
    path = tmp_path / "fuzz.npz"
    _write(path, fields, meta_extra)
    try:
        clip = load_clip(path)
    except ClipFormatError as exc:
        assert str(exc).startswith(str(path))
        return
    _assert_valid(clip)


@FUZZ
@given(st.binary(max_size=512))
def test_random_bytes_are_a_clip_error(tmp_path, data):
    path = tmp_path / "bytes.npz"
    path.write_bytes(data)
    try:
        load_clip(path)
    except ClipFormatError:
        return
    raise AssertionError("random bytes loaded as a clip")
