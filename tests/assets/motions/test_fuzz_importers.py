"""Fuzzing the importers' parsers: any file is parsed or raises ClipFormatError.

``dog-keypoints`` text (rows of random cells: numbers, NaN, inf, huge, words, ragged rows),
``motion-imitation`` and ``deepmimic`` JSON (random objects, frame durations, frames, loop
switches), format detection and the trim-point file beside a dog capture. Nothing may raise
another exception or hang. Derandomized.
"""

from __future__ import annotations

import json
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadmimic.assets.motions.clip import ClipFormatError
from quadmimic.assets.motions.deepmimic import DEEPMIMIC_FRAME_WIDTH, deepmimic_frames
from quadmimic.assets.motions.importers import (
    DOG_CLIPS_INFO,
    DOG_FPS,
    FORMATS,
    LAIKAGO_FRAME_WIDTH,
    _motion_imitation_frames,
    detect_format,
    read_dog_keypoints,
    read_trim_points,
)

FUZZ = settings(
    max_examples=60,
    deadline=2000,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

_CELL = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-3.0, 3.0).map(repr),
    st.sampled_from(["", "nan", "inf", "1e400", "-1e308", "x", "1e5", "0"]),
)


@st.composite
def _dog_text(draw) -> str:
    rows = []
    for _ in range(draw(st.integers(0, 4))):
        width = draw(st.sampled_from([81, 81, 81, 80, 82, 0]))
        cells = draw(st.lists(_CELL, min_size=width, max_size=width))
        rows.append(",".join(cells) + draw(st.sampled_from(["", ","])))
    return "\n".join(rows) + draw(st.sampled_from(["", "\n", "{"]))


@FUZZ
@given(_dog_text())
def test_dog_keypoints_parse_or_raise_a_clip_error(tmp_path, text):
    path = tmp_path / "fuzz_joint_pos.txt"
    path.write_text(text, encoding="utf-8")
    try:
        keypoints = read_dog_keypoints(path)
    except ClipFormatError as exc:
        assert str(path) in str(exc)
        return
    assert keypoints.fps == DOG_FPS and len(keypoints.hips) >= 2
    assert np.isfinite(keypoints.hips).all() and np.abs(keypoints.toes).max() <= 1e4


_NUMBER = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-2.0, 2.0),
    st.integers(-(10**400), 10**400),
    st.booleans(),
    st.text(max_size=2),
    st.none(),
)


@st.composite
def _motion_imitation(draw) -> dict:
    frames = [
        draw(
            st.lists(
                st.one_of(st.floats(-1.0, 1.0), _NUMBER),
                min_size=draw(st.sampled_from([LAIKAGO_FRAME_WIDTH, LAIKAGO_FRAME_WIDTH, 3])),
                max_size=LAIKAGO_FRAME_WIDTH,
            )
        )
        for _ in range(draw(st.integers(0, 4)))
    ]
    data = {
        "FrameDuration": draw(st.one_of(st.floats(0.001, 1.0), _NUMBER)),
        "Frames": draw(st.one_of(st.just(frames), _NUMBER)),
        "LoopMode": "Wrap",
    }
    for key in draw(st.lists(st.sampled_from(["FrameDuration", "Frames"]), max_size=1)):
        data.pop(key)
    return data


@FUZZ
@given(st.one_of(_motion_imitation(), _NUMBER, st.lists(st.integers(), max_size=3)))
def test_motion_imitation_json_parses_or_raises_a_clip_error(tmp_path, data):
    path = tmp_path / "fuzz.txt"
    path.write_text(json.dumps(data), encoding="utf-8")
    try:
        frames, duration, _extra = _motion_imitation_frames(path)
    except ClipFormatError as exc:
        assert str(path) in str(exc)
        return
    assert frames.shape[1] == LAIKAGO_FRAME_WIDTH and len(frames) >= 2
    assert np.isfinite(frames).all() and math.isfinite(duration)
    assert 1e-3 <= duration <= 1.0


@st.composite
def _deepmimic(draw) -> dict:
    width = draw(st.sampled_from([DEEPMIMIC_FRAME_WIDTH, DEEPMIMIC_FRAME_WIDTH, 19, 44]))
    value = st.one_of(st.floats(-1.0, 1.0), _NUMBER)
    frames = [
        [
            draw(st.one_of(st.floats(0.01, 0.2), _NUMBER)),
            *draw(st.lists(value, min_size=width - 1, max_size=width - 1)),
        ]
        for _ in range(draw(st.integers(0, 4)))
    ]
    data = {
        "Loop": draw(st.one_of(st.sampled_from(["wrap", "none", "Wrap", "x"]), _NUMBER)),
        "Frames": draw(st.one_of(st.just(frames), _NUMBER)),
    }
    for key in ("EnableCycleOffsetPosition", "EnableCycleOffsetRotation"):
        if draw(st.booleans()):
            data[key] = draw(st.one_of(st.booleans(), _NUMBER))
    return data


@FUZZ
@given(st.one_of(_deepmimic(), _NUMBER, st.lists(st.integers(), max_size=3)))
def test_deepmimic_json_parses_or_raises_a_clip_error(tmp_path, data):
    path = tmp_path / "fuzz_walk.txt"
    path.write_text(json.dumps(data), encoding="utf-8")
    try:
        times, frames, loop = deepmimic_frames(path)
    except ClipFormatError as exc:
        assert str(path) in str(exc)
        return
    assert frames.shape == (len(times), LAIKAGO_FRAME_WIDTH) and len(times) >= 2
    assert np.isfinite(frames).all() and (np.diff(times) >= 1e-3).all()
    np.testing.assert_allclose(np.linalg.norm(frames[:, 3:7], axis=1), 1.0)
    assert loop.mode in ("wrap", "clamp")


@FUZZ
@given(st.one_of(_deepmimic(), _motion_imitation(), _NUMBER))
def test_format_detection_names_a_format_or_raises_a_clip_error(tmp_path, data):
    path = tmp_path / "fuzz_any.txt"
    path.write_text(json.dumps(data), encoding="utf-8")
    try:
        assert detect_format(path) in FORMATS
    except ClipFormatError as exc:
        assert str(path) in str(exc)


@FUZZ
@given(st.binary(max_size=256))
def test_random_bytes_are_a_clip_error(tmp_path, data):
    path = tmp_path / "bytes_joint_pos.txt"
    path.write_bytes(data)
    for parse in (read_dog_keypoints, _motion_imitation_frames, deepmimic_frames):
        try:
            parse(path)
        except ClipFormatError:
            continue
        raise AssertionError(f"{parse.__name__} parsed random bytes")


@FUZZ
@given(st.lists(st.text(alphabet="ab_ (1234567890)-.x", max_size=20), max_size=4))
def test_trim_points_parse_or_raise_a_clip_error(tmp_path, rows):
    (tmp_path / DOG_CLIPS_INFO).write_text("header\n" + "\n".join(f"o ab {r}" for r in rows))
    try:
        start, end = read_trim_points(tmp_path / "ab_joint_pos.txt")
    except ClipFormatError:
        return
    assert isinstance(start, int) and (end is None or isinstance(end, int))
