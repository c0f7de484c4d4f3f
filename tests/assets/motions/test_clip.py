"""Clip files: round trip, determinism, and one clear error per kind of malformed input."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from quadmimic.assets.motions.builtin import trot_clip
from quadmimic.assets.motions.clip import ClipFormatError, MotionClip, load_clip, save_clip


@pytest.fixture()
def clip() -> MotionClip:
    return trot_clip(duration=1.0)


def test_round_trip(tmp_path, clip):
    path = save_clip(clip, tmp_path / "trot.npz")
    loaded = load_clip(path)
    assert (loaded.name, loaded.motion_type, loaded.fps) == (clip.name, clip.motion_type, clip.fps)
    np.testing.assert_array_equal(loaded.root_pos, clip.root_pos)
    np.testing.assert_array_equal(loaded.root_quat, clip.root_quat)
    np.testing.assert_array_equal(loaded.joint_pos, clip.joint_pos)
    assert loaded.info == clip.info
    assert loaded.duration == pytest.approx(1.0)


def test_same_clip_gives_identical_bytes(tmp_path, clip):
    a = save_clip(clip, tmp_path / "a.npz").read_bytes()
    b = save_clip(trot_clip(duration=1.0), tmp_path / "b.npz").read_bytes()
    assert a == b


def test_save_leaves_no_temporary_files(tmp_path, clip):
    save_clip(clip, tmp_path / "x.npz")
    assert [p.name for p in tmp_path.iterdir()] == ["x.npz"]


def _rewrite(path, tmp_path, meta_patch=None, arrays=None):
    """Write a clip file with a tampered meta document or arrays."""
    with np.load(path) as data:
        contents = {k: data[k] for k in data.files}
    meta = json.loads(contents["meta"].tobytes())
    meta.update(meta_patch or {})
    contents["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    contents.update(arrays or {})
    out = tmp_path / "bad.npz"
    np.savez(out, **contents)
    return out


@pytest.mark.parametrize(
    ("meta_patch", "arrays", "message"),
    [
        ({"version": 99}, None, "unknown clip format version 99"),
        ({"format": "bvh"}, None, "meta.format"),
        ({"fps": 0}, None, r"fps must be in \[1, 1000\]"),
        ({"fps": -60}, None, r"fps must be in \[1, 1000\]"),
        ({"motion_type": "moonwalk"}, None, "unknown motion_type 'moonwalk'"),
        ({"quat_order": "xyzw"}, None, "quat_order must be 'wxyz'"),
        (None, {"root_quat": np.ones((61, 3))}, r"root_quat has shape \(61, 3\)"),
        (None, {"joint_pos": np.zeros((60, 12))}, "joint_pos has 60 frames but root_pos has 61"),
        (None, {"root_quat": np.tile([2.0, 0, 0, 0], (61, 1))}, "root_quat is not unit at frame 0"),
    ],
)
def test_malformed_file_raises_one_clear_error(tmp_path, clip, meta_patch, arrays, message):
    path = _rewrite(save_clip(clip, tmp_path / "ok.npz"), tmp_path, meta_patch, arrays)
    with pytest.raises(ClipFormatError, match=message) as err:
        load_clip(path)
    assert str(path) in str(err.value)


def test_nan_is_reported_with_its_frame(tmp_path, clip):
    joints = clip.joint_pos.copy()
    joints[17, 4] = np.nan
    path = _rewrite(save_clip(clip, tmp_path / "ok.npz"), tmp_path, arrays={"joint_pos": joints})
    with pytest.raises(ClipFormatError, match="joint_pos has a non-finite value at frame 17"):
        load_clip(path)


def test_not_a_clip_file(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_text("hello")
    with pytest.raises(ClipFormatError, match="not a quadmimic clip file"):
        load_clip(junk)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("x.npy", b"")
    (tmp_path / "nometa.npz").write_bytes(buffer.getvalue())
    with pytest.raises(ClipFormatError, match=r"nometa\.npz"):
        load_clip(tmp_path / "nometa.npz")
    with pytest.raises(ClipFormatError, match="no such file"):
        load_clip(tmp_path / "absent.npz")


def test_in_memory_validation_names_the_clip():
    with pytest.raises(ClipFormatError, match="clip 'x': clip has 0 frames; a clip needs 2"):
        MotionClip("x", "stand", 60.0, np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 12)))


def test_quaternions_within_tolerance_are_normalised(clip):
    slightly_off = MotionClip(
        "y", "trot", 60.0, clip.root_pos, clip.root_quat * 1.0005, clip.joint_pos
    )
    np.testing.assert_allclose(np.linalg.norm(slightly_off.root_quat, axis=1), 1.0, atol=1e-15)
