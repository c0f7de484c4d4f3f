"""Clip values with no physical meaning are refused where the clip is read, in one line.

Each case comes from a hostile-input probe: a fps of 1e-300 passed the check and hung the
first evaluation, a one-frame clip counted as tracked, complex arrays lost their imaginary
part, a root 1e30 m up trained with exit status 0, two clips shared one name, and a
directory manifest read files outside its directory.
"""

from __future__ import annotations

import dataclasses
import io
import json
import zipfile

import numpy as np
import pytest

from quadmimic.assets.motions.builtin import stand_clip, trot_clip
from quadmimic.assets.motions.clip import ClipFormatError, MotionClip, load_clip, save_clip
from quadmimic.assets.motions.clipsets import load_clip_set
from quadmimic.assets.motions.datasets import DatasetError


def _fields(clip: MotionClip, **changes) -> dict:
    values = {f.name: getattr(clip, f.name) for f in dataclasses.fields(clip)}
    return {**values, **changes}


def _rewrite(path, **replace) -> None:
    """Replace members of a clip archive (arrays or ``meta`` as a dict)."""
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    for key, value in replace.items():
        if key == "meta":
            value = np.frombuffer(json.dumps(value).encode(), dtype=np.uint8)
        buffer = io.BytesIO()
        np.lib.format.write_array(buffer, np.asarray(value), allow_pickle=False)
        members[f"{key}.npy"] = buffer.getvalue()
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)


def _meta(path) -> dict:
    with np.load(path) as data:
        return json.loads(data["meta"].tobytes().decode())


@pytest.mark.parametrize(
    ("fps", "text"),
    [
        (1e-300, "fps must be in [1, 1000] (Hz: 1 Hz to 1 kHz), got 1e-300"),
        (0.5, "fps must be in [1, 1000]"),
        (1e6, "fps must be in [1, 1000]"),
        (float("nan"), "fps must be finite"),
        (10**400, "fps must be finite"),
        ("60", "fps must be a number"),
        (True, "fps must be a number"),
    ],
)
def test_fps_out_of_range_is_refused_naming_the_file(tmp_path, fps, text):
    path = save_clip(trot_clip(duration=1.0), tmp_path / "trot.npz")
    _rewrite(path, meta={**_meta(path), "fps": fps})
    with pytest.raises(ClipFormatError) as info:
        load_clip(path)
    assert str(info.value).startswith(str(path))
    assert text in str(info.value)


def test_a_one_frame_clip_is_refused():
    clip = stand_clip(duration=1.0)
    with pytest.raises(ClipFormatError, match=r"clip has 1 frames; a clip needs 2 to 1000000"):
        MotionClip(
            **_fields(
                clip,
                root_pos=clip.root_pos[:1],
                root_quat=clip.root_quat[:1],
                joint_pos=clip.joint_pos[:1],
            )
        )


def test_complex_arrays_are_refused_not_truncated(tmp_path):
    path = save_clip(trot_clip(duration=1.0), tmp_path / "trot.npz")
    with np.load(path) as data:
        joints = data["joint_pos"] + 1j
    _rewrite(path, joint_pos=joints)
    with pytest.raises(ClipFormatError, match=r"joint_pos has complex values"):
        load_clip(path)
    clip = trot_clip(duration=1.0)
    with pytest.raises(ClipFormatError, match=r"root_pos has complex values"):
        MotionClip(**_fields(clip, root_pos=clip.root_pos.astype(complex)))


def test_text_arrays_are_refused(tmp_path):
    path = save_clip(trot_clip(duration=1.0), tmp_path / "trot.npz")
    _rewrite(path, root_pos=np.array([["a", "b", "c"]] * 61))
    with pytest.raises(ClipFormatError, match=r"root_pos has dtype <U1, not numbers"):
        load_clip(path)


def test_a_root_far_from_the_origin_is_refused():
    clip = stand_clip(duration=1.0)
    root = clip.root_pos.copy()
    root[7, 2] = 1e30
    with pytest.raises(ClipFormatError, match=r"root_pos is 1e\+30 at frame 7, beyond ±10000"):
        MotionClip(**_fields(clip, root_pos=root))


def test_joint_angles_in_degrees_are_refused():
    clip = stand_clip(duration=1.0)
    with pytest.raises(ClipFormatError, match=r"joint_pos is .* beyond ±6\.28319"):
        MotionClip(**_fields(clip, joint_pos=np.degrees(clip.joint_pos)))


def test_info_must_be_an_object(tmp_path):
    path = save_clip(trot_clip(duration=1.0), tmp_path / "trot.npz")
    _rewrite(path, meta={**_meta(path), "info": [1, 2]})
    with pytest.raises(ClipFormatError, match="info must be a JSON object"):
        load_clip(path)


def test_arrays_named_only_in_meta_are_missing(tmp_path):
    path = save_clip(trot_clip(duration=1.0), tmp_path / "trot.npz")
    with zipfile.ZipFile(path) as archive:
        members = {n: archive.read(n) for n in archive.namelist() if n != "root_pos.npy"}
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    _rewrite(path, meta={**_meta(path), "root_pos": [0, 0, 0]})
    with pytest.raises(ClipFormatError, match="missing 'root_pos'"):
        load_clip(path)


def test_two_clips_with_one_name_are_refused(tmp_path):
    save_clip(trot_clip(duration=1.0), tmp_path / "a.npz")
    save_clip(trot_clip(duration=2.0), tmp_path / "b.npz")
    with pytest.raises(
        ClipFormatError, match=r"two clips are named 'trot_0\.5mps'.*a\.npz and .*b\.npz"
    ):
        load_clip_set(str(tmp_path))


@pytest.mark.parametrize(
    "file", ["../outside.npz", "../../x.npz", "/etc/passwd", "sub/../../o.npz"]
)
def test_a_manifest_entry_outside_its_directory_is_refused(tmp_path, file):
    folder = tmp_path / "clips"
    folder.mkdir()
    save_clip(trot_clip(duration=1.0), tmp_path / "outside.npz")
    (folder / "manifest.json").write_text(json.dumps({"clips": [{"file": file}]}))
    with pytest.raises(DatasetError, match=r"resolves outside|not a plain file name"):
        load_clip_set(str(folder))


@pytest.mark.parametrize("entry", ["trot.npz", {"name": "x"}, {"file": 3}])
def test_a_malformed_manifest_entry_is_refused(tmp_path, entry):
    save_clip(trot_clip(duration=1.0), tmp_path / "trot.npz")
    (tmp_path / "manifest.json").write_text(json.dumps({"clips": [entry]}))
    with pytest.raises(DatasetError, match="has no 'file' name"):
        load_clip_set(str(tmp_path))


def test_a_manifest_inside_its_directory_still_loads(tmp_path):
    # Entries are plain file names of the manifest's own folder (a sub-folder is refused too).
    save_clip(trot_clip(duration=1.0), tmp_path / "trot.npz")
    (tmp_path / "manifest.json").write_text(json.dumps({"clips": [{"file": "trot.npz"}]}))
    assert [c.name for c in load_clip_set(str(tmp_path))] == ["trot_0.5mps"]


@pytest.mark.parametrize("fps", [1e-300, 0.0, float("inf"), 1e6])
def test_a_dataset_spec_bounds_its_fps(fps):
    from quadmimic.assets.motions.datasets import ClipGroup, DatasetSpec

    with pytest.raises(DatasetError, match=r"DatasetSpec x: fps must be"):
        DatasetSpec("x", (ClipGroup("trot", 1),), seed=0, fps=fps)
