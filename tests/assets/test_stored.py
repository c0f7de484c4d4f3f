"""Reading stored files safely: names that become paths, bounded JSON and .npz (fuzz of the
hostile inputs a damaged or planted data directory holds)."""

from __future__ import annotations

import io
import json
import time
import zipfile

import numpy as np
import pytest

from quadmimic.assets.stored import (
    MAX_JSON_DEPTH,
    DamagedFileError,
    child_path,
    parse_json,
    read_bounded,
    read_json,
    read_npz,
    safe_name,
)


@pytest.mark.parametrize("name", ["trot_000", "star-mujoco-mu0.3-iter4", "a b", "ü.npz", "x..y"])
def test_plain_names_pass(name):
    assert safe_name(name, "clip name") == name


@pytest.mark.parametrize(
    "name",
    ["", ".", "..", "../x", "a/b", "/etc/passwd", "a\\b", ".hidden", "a\0b", "a\nb", "x" * 300, 7],
)
def test_names_that_could_leave_their_folder_are_refused(tmp_path, name):
    with pytest.raises(DamagedFileError, match=r"manifest\.json"):
        child_path(tmp_path, name, "clip file", tmp_path / "manifest.json")


def test_json_nested_too_deep_is_one_error_not_a_recursion(tmp_path):
    for depth in (MAX_JSON_DEPTH + 1, 5_000, 100_000):
        path = tmp_path / "deep.json"
        path.write_text("[" * depth + "]" * depth)
        with pytest.raises(DamagedFileError, match=r"deep\.json: JSON nested too deep"):
            read_json(path, object_only=False)
    assert parse_json("[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH, "x") is not None


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "not valid JSON"),
        ("{", "not valid JSON"),
        ("[1, 2]", "must hold a JSON object, got list"),
        (b"\xff\xfe{}", "not valid JSON"),
    ],
)
def test_damaged_json_names_the_file_and_the_remedy(tmp_path, text, message):
    path = tmp_path / "summary.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(DamagedFileError, match=message) as err:
        read_json(path, remedy="delete it")
    assert str(path) in str(err.value) and str(err.value).endswith("delete it")


def test_reads_are_bounded_and_regular_files_only(tmp_path):
    began = time.perf_counter()
    with pytest.raises(DamagedFileError, match="not a regular file"):
        read_bounded("/dev/zero", 1000)
    big = tmp_path / "big.json"
    big.write_bytes(b" " * 2000)
    with pytest.raises(DamagedFileError, match="larger than 1000 bytes"):
        read_bounded(big, 1000)
    with pytest.raises(DamagedFileError, match="is a directory"):
        read_json(tmp_path)
    with pytest.raises(FileNotFoundError):
        read_json(tmp_path / "absent.json")
    assert time.perf_counter() - began < 1.0


def _npz_declaring(path, shape, dtype="<f8", payload=b""):
    """An .npz whose one member's header declares ``shape`` but holds only ``payload``."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": dtype, "fortran_order": False, "shape": shape}
    )
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("a.npy", header.getvalue() + payload)


def test_an_array_declaring_gigabytes_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "bomb.npz"
    _npz_declaring(path, (2_500_000_000, 12), payload=b"\0" * 10_000)
    began = time.perf_counter()
    with pytest.raises(DamagedFileError, match=r"bomb\.npz: a declares shape"):
        read_npz(path)
    assert time.perf_counter() - began < 1.0


def test_object_arrays_and_junk_members_are_refused(tmp_path):
    path = tmp_path / "x.npz"
    _npz_declaring(path, (3,), dtype="|O")
    with pytest.raises(DamagedFileError, match="not plain numbers"):
        read_npz(path)
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("time.npy", b"\x93NUMPY garbage")
    with pytest.raises(DamagedFileError, match=r"x\.npz: not a readable \.npz"):
        read_npz(path)
    path.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(DamagedFileError, match=r"x\.npz"):
        read_npz(path)


def test_a_valid_npz_reads_back(tmp_path):
    path = tmp_path / "ok.npz"
    np.savez(path, time=np.arange(5.0), pos=np.ones((5, 3)))
    data = read_npz(path, check=lambda key, shape, dtype: None)
    assert sorted(data) == ["pos", "time"] and data["pos"].shape == (5, 3)
    assert json.dumps(sorted(data))  # plain keys
