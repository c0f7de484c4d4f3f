"""Hostile clip files and clip directories: names that would become paths elsewhere, arrays
declaring more memory than a clip can hold, damaged or planted manifests."""

from __future__ import annotations

import io
import json
import time
import zipfile

import numpy as np
import pytest

from quadmimic.assets.motions.builtin import trot_clip
from quadmimic.assets.motions.clip import ClipFormatError, load_clip, save_clip
from quadmimic.assets.motions.datasets import DatasetError, clip_files


@pytest.fixture()
def clip_dir(tmp_path):
    folder = tmp_path / "set"
    folder.mkdir()
    save_clip(trot_clip(duration=0.5), folder / "trot.npz")
    save_clip(trot_clip(duration=0.5), folder / "trot2.npz")
    return folder


@pytest.mark.parametrize("name", ["../../escaped", "a/b", ".hidden", "x\0y"])
def test_a_clip_whose_name_is_a_path_is_refused_when_read(tmp_path, name):
    clip = trot_clip(duration=0.5)
    object.__setattr__(clip, "name", name)  # what a hand-made file could say
    path = save_clip(clip, tmp_path / "odd.npz")
    with pytest.raises(ClipFormatError, match=r"odd\.npz: clip name .* is not a plain file name"):
        load_clip(path)


def _declaring(path, key, shape):
    """A clip file whose ``key`` declares ``shape`` (its data a few zero bytes)."""
    meta = json.dumps({"format": "quadmimic-clip", "version": 1}).encode()
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        if key != "meta":
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.frombuffer(meta, np.uint8))
            archive.writestr("meta.npy", buffer.getvalue())
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            header, {"descr": "<f8", "fortran_order": False, "shape": shape}
        )
        archive.writestr(f"{key}.npy", header.getvalue() + b"\0" * 4096)


@pytest.mark.parametrize(
    "key, shape, message",
    [
        ("joint_pos", (2_500_000_000, 12), "declares 2500000000 frames"),
        ("root_pos", (100, 3, 4), r"has shape \(100, 3, 4\)"),
        ("meta", (10**9,), "at most"),
    ],
)
def test_declared_shapes_are_checked_before_the_data_is_read(tmp_path, key, shape, message):
    path = tmp_path / "bomb.npz"
    _declaring(path, key, shape)
    began = time.perf_counter()
    with pytest.raises(ClipFormatError, match=message):
        load_clip(path)
    assert time.perf_counter() - began < 1.0


@pytest.mark.parametrize(
    "manifest, message",
    [
        ('{"clips": [{"file": "trot', "not valid JSON"),
        ("[" * 20_000 + "]" * 20_000, "nested too deep"),
        ('{"clips": []}', "non-empty list"),
        ('{"clips": "trot.npz"}', "non-empty list"),
        ('{"clips": [{"file": "../x.npz"}]}', "not a plain file name"),
        ('{"clips": [{"file": "/etc/hostname"}]}', "not a plain file name"),
        ('{"clips": [{"name": "trot.npz"}]}', "has no 'file' name"),
    ],
)
def test_a_damaged_or_planted_manifest_is_refused_not_ignored(clip_dir, manifest, message):
    (clip_dir / "manifest.json").write_text(manifest)
    with pytest.raises(DatasetError, match=message) as err:
        clip_files(str(clip_dir))
    assert "manifest.json" in str(err.value)


def test_a_directory_without_a_manifest_uses_its_clips(clip_dir):
    assert [p.name for p in clip_files(str(clip_dir))] == ["trot.npz", "trot2.npz"]
    (clip_dir / "manifest.json").write_text(json.dumps({"clips": [{"file": "trot2.npz"}]}))
    assert [p.name for p in clip_files(str(clip_dir))] == ["trot2.npz"]
