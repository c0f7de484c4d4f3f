"""Dataset specs, deterministic cached builds (and their repair), loading, Table I."""

from __future__ import annotations

import hashlib
import json
import threading
import time

import numpy as np
import pytest

from quadmimic.assets.motions.builtin import trot_clip
from quadmimic.assets.motions.clip import ClipFormatError, save_clip
from quadmimic.assets.motions.clipsets import load_clip_set
from quadmimic.assets.motions.datasets import (
    DATASETS,
    MANIFEST,
    PENDING,
    TABLE_ONE,
    ClipGroup,
    DatasetError,
    DatasetSpec,
    build_dataset,
    dataset_dir,
    dataset_status,
    get_spec,
    table_one,
)
from quadmimic.assets.motions.generator import GENERATED_TYPES
from quadmimic.assets.motions.quality import check_clips, quality_table
from quadmimic.envs.motion_library import MotionLibrary


def _hashes(root) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.iterdir())
            if p.suffix in (".npz", ".json")}  # fmt: skip


def test_paper_spec_is_table_one():
    spec = DATASETS["paper"]
    assert spec.counts == {key: count for key, _, count in TABLE_ONE}
    assert spec.num_clips == 701 and len(spec.counts) == 15
    assert {g.duration for g in spec.groups} == {10.0} and spec.fps == 60.0
    assert spec.counts["pace"] == 200 and spec.counts["jump"] == 200
    assert spec.counts["random_mixed"] == 92


def test_other_specs():
    validation = DATASETS["validation"]
    assert validation.counts == {"random_mixed": 47, "star": 1}
    assert {g.motion_type: g.duration for g in validation.groups} == {
        "random_mixed": 30.0,
        "star": 40.0,
    }
    seeds = {spec.seed for spec in DATASETS.values()}
    assert len(seeds) == len(DATASETS)  # validation clips never coincide with training ones
    nightly = DATASETS["nightly"]
    assert set(nightly.counts) == set(GENERATED_TYPES) and nightly.num_clips <= 25
    assert DATASETS["smoke"].num_clips == 5
    # Table I at one tenth: every type kept, the same imbalance (pace and jump the largest).
    tenth = DATASETS["findings"].counts
    assert set(tenth) == set(GENERATED_TYPES) and min(tenth.values()) == 1
    assert tenth["pace"] == tenth["jump"] == 20 and DATASETS["findings"].num_clips == 75


def test_spec_validation():
    with pytest.raises(DatasetError, match="no generator for 'imported'"):
        ClipGroup("imported", 1)
    with pytest.raises(DatasetError, match="count"):
        ClipGroup("trot", 0)
    with pytest.raises(DatasetError, match="twice"):
        DatasetSpec("x", (ClipGroup("trot", 1), ClipGroup("trot", 2)), seed=1)
    with pytest.raises(DatasetError, match="bad name"):
        DatasetSpec("../x", (ClipGroup("trot", 1),), seed=1)
    with pytest.raises(DatasetError, match="seed"):
        DatasetSpec("x", (ClipGroup("trot", 1),), seed=-1)


def test_unknown_names_list_the_known_ones():
    with pytest.raises(DatasetError, match=r"unknown dataset 'nope' \(known: paper, valid"):
        get_spec("nope")
    with pytest.raises(DatasetError, match=r"neither a dataset .* nor an existing"):
        load_clip_set("nope")


def test_build_is_deterministic_cached_and_forced_rebuilds_are_identical(tmp_path, monkeypatch):
    root = build_dataset("smoke")
    assert root == dataset_dir("smoke") and dataset_status("smoke") == "built"
    first = _hashes(root)
    assert len(first) == 6  # 5 clips + manifest
    manifest = json.loads((root / MANIFEST).read_text())
    assert manifest["counts"] == DATASETS["smoke"].counts
    assert manifest["spec"]["seed"] == DATASETS["smoke"].seed
    assert {c["file"]: c["sha256"] for c in manifest["clips"]} == {
        k: v for k, v in first.items() if k.endswith(".npz")
    }
    stamps = {p.name: p.stat().st_mtime_ns for p in root.glob("*.npz")}
    build_dataset("smoke")  # cached: nothing rewritten
    assert {p.name: p.stat().st_mtime_ns for p in root.glob("*.npz")} == stamps
    build_dataset("smoke", force=True)
    assert _hashes(root) == first
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path / "elsewhere"))
    other = build_dataset("smoke")
    assert other != root and _hashes(other) == first  # same seed, byte-identical files


def test_an_interrupted_build_is_detected_and_finished():
    root = build_dataset("smoke")
    good = _hashes(root)
    # As if killed halfway: the pending marker, no manifest, one clip missing, one cut short,
    # a temp file left behind.
    manifest = json.loads((root / MANIFEST).read_text())
    (root / PENDING).write_text(json.dumps({k: manifest[k] for k in ("spec", "generator_version")}))
    (root / MANIFEST).unlink()
    (root / "jump_000.npz").unlink()
    cut = root / "sit_000.npz"
    cut.write_bytes(cut.read_bytes()[:1000])
    (root / ".trot_000.npz.tmp123").write_bytes(b"junk")
    kept = (root / "trot_000.npz").stat().st_mtime_ns
    assert dataset_status("smoke") == "partial"
    build_dataset("smoke")
    assert _hashes(root) == good and dataset_status("smoke") == "built"
    assert not (root / PENDING).exists() and not list(root.glob(".*tmp*"))
    assert (root / "trot_000.npz").stat().st_mtime_ns == kept  # finished, not redone


def test_a_changed_clip_is_regenerated():
    root = build_dataset("smoke")
    good = _hashes(root)
    save_clip(trot_clip(duration=1.0), root / "trot_000.npz")  # valid file, wrong content
    (root / "stray_000.npz").write_bytes(b"not ours")
    build_dataset("smoke")
    assert _hashes(root) == good


def test_concurrent_builds_wait_for_each_other():
    errors: list[BaseException] = []

    def build():
        try:
            build_dataset("smoke")
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=build) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and dataset_status("smoke") == "built"


def test_a_clip_set_is_a_name_a_directory_or_a_file(tmp_path):
    lib = MotionLibrary.from_clip_set("smoke")
    assert len(lib) == 5 and lib.names[0] == "trot_000"
    assert lib.motion_types == ("trot", "jump", "turn_left_in_place", "sit", "random_mixed")
    root = dataset_dir("smoke")
    assert MotionLibrary.from_clip_set(str(root)).names == lib.names  # manifest order
    one = MotionLibrary.from_clip_set(str(root / "sit_000.npz"))
    assert one.names == ("sit_000",) and one.num_frames.tolist() == [241]
    np.testing.assert_array_equal(one.joint_pos, lib.joint_pos[lib.start[3] : lib.start[4]])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ClipFormatError, match=r"no \.npz clip files"):
        load_clip_set(str(empty))
    bad = tmp_path / "bad.npz"
    bad.write_text("hello")
    with pytest.raises(ClipFormatError, match=r"bad\.npz"):
        load_clip_set(str(bad))


def test_load_without_build_refuses_a_missing_dataset():
    with pytest.raises(DatasetError, match=r"not built .*bench motions build nightly"):
        load_clip_set("nightly", build=False)
    assert dataset_status("nightly") == "missing"


def test_table_one_counts_clips_on_disk(tmp_path):
    table = table_one("smoke")
    assert list(table.columns) == ["Motion Type", "Number of Clips"]
    assert list(table["Motion Type"][:15]) == [title for _, title, _ in TABLE_ONE]
    counts = dict(zip(table["Motion Type"], table["Number of Clips"], strict=True))
    assert counts["Trot"] == 1 and counts["Sit"] == 1 and counts["Pace"] == 0
    assert counts["Total"] == 5
    # Any directory of clips: counted from each file's own motion type.
    save_clip(trot_clip(duration=1.0), tmp_path / "a.npz")
    save_clip(trot_clip(duration=1.0), tmp_path / "b.npz")
    counts = dict(table_one(str(tmp_path)).itertuples(index=False))
    assert counts["Trot"] == 2 and counts["Total"] == 2


# The generator's clips that the feasibility check flags: on the 30 s random-mixed traces a
# hind foot lands where the fore foot of its side still is (foot-on-foot self-collision, at most
# 16 mm deep, 1-10 frames). The kinematic checks pass on every clip. Pinned so that a change
# of the generator or of the check shows here.
KNOWN_INFEASIBLE = {
    "smoke": set(),
    "nightly": set(),
    "validation": {
        "random_mixed_001",
        "random_mixed_008",
        "random_mixed_015",
        "random_mixed_016",
        "random_mixed_034",
        "random_mixed_046",
        "random_mixed_054",
    },
}


# validation: 48 clips of 30-40 s through the feasibility check (per-frame collision): minutes,
# nightly; smoke and nightly run by default.
@pytest.mark.parametrize(
    "name", ["smoke", "nightly", pytest.param("validation", marks=pytest.mark.slow)]
)
def test_every_generated_dataset_passes_the_quality_check(name):
    clips = load_clip_set(name)
    assert len(clips) == get_spec(name).num_clips
    results = check_clips(clips)
    kinematic = [r for r in results if r.kinematic_failures]
    assert not kinematic, quality_table(kinematic)
    infeasible = {r.name for r in results if not r.passed}
    assert infeasible <= KNOWN_INFEASIBLE[name], quality_table(r for r in results if not r.passed)
    for r in results:
        if r.name in infeasible:
            assert all("self-collision" in f for f in r.failures), r.failures
    if name == "validation":
        assert {round(c.duration) for c in clips} == {30, 40}


@pytest.mark.slow
def test_paper_builds_in_minutes_with_table_one_counts():
    start = time.perf_counter()
    build_dataset("paper")
    seconds = time.perf_counter() - start
    assert seconds < 300
    counts = dict(table_one("paper").itertuples(index=False))
    assert {title: counts[title] for _, title, _ in TABLE_ONE} == {
        title: n for _, title, n in TABLE_ONE
    }
    assert counts["Total"] == 701
    results = check_clips(load_clip_set("paper"))
    failed = [r for r in results if not r.passed]
    assert not failed, quality_table(failed)
