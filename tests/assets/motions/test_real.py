"""The ``real`` dataset: where it looks, its one-line error, its build and provenance."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from quadmimic.assets.motions import real
from quadmimic.assets.motions.clip import load_clip
from quadmimic.assets.motions.clipsets import load_clip_set, resolve_clip
from quadmimic.assets.motions.importers import IMPORTER_VERSION, read_trim_points
from quadmimic.assets.motions.quality import check_clips, quality_table
from quadmimic.benchmark.cli import main


def test_the_folder_is_the_setting_else_shared_beside_the_checkout(monkeypatch, tmp_path):
    monkeypatch.setenv(real.REAL_MOTIONS_ENV, str(tmp_path))
    assert real.real_motions_dir() == tmp_path
    monkeypatch.delenv(real.REAL_MOTIONS_ENV)
    checkout = Path(real.__file__).resolve().parents[2]
    assert real.real_motions_dir() == checkout.parent / "shared" / "motions"


def test_without_the_files_real_is_one_clear_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv(real.REAL_MOTIONS_ENV, str(tmp_path / "nowhere"))
    assert not real.available() and real.real_status() == "no sources"
    with pytest.raises(real.RealMotionsMissing, match="set QUADMIMIC_REAL_MOTIONS"):
        load_clip_set("real")
    for command in (["motions", "build", "real"], ["motions", "check", "real"]):
        assert main(command) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and err.startswith("bench: error: dataset 'real'")
        assert "Traceback" not in err and "nowhere" in err


def real_trim(source: real.RealSource) -> tuple[int, int | None]:
    return read_trim_points(real.real_motions_dir() / source.file)


@pytest.fixture
def built(real_home) -> Path:
    """``real`` built once per session, in a data directory of its own (read-only)."""
    return real_home


@pytest.fixture
def in_built(built, shared_motions, monkeypatch) -> Path:
    monkeypatch.setenv("QUADMIMIC_HOME", str(built))
    monkeypatch.setenv(real.REAL_MOTIONS_ENV, str(shared_motions))
    return built / "motions" / "real"


# The real clips the feasibility check still flags after retargeting: none. The retargeter
# keeps non-foot geoms off the floor, moves swing feet around the other legs (dog_run01's
# hind foot on its fore foot, dog_turn00's crossed fore legs: 48 frames, importer 3), and
# since importer 5 moves planted feet's locks apart and lifts a leaving fore foot over a
# landing hind one (dog_turn00's last 7 frames).
KNOWN_SELF_COLLIDING: set[str] = set()


def test_every_real_file_imports_and_passes_looped_ones_at_ten_seconds(in_built):
    clips = load_clip_set("real")
    assert [c.name for c in clips] == [s.name for s in real.SOURCES]
    assert len(clips) == 15
    results = check_clips(clips)
    assert not [r for r in results if r.kinematic_failures], quality_table(results)
    # Every non-foot geom clears the floor under the sag margin, on all 15.
    assert all(r.sag_clearance >= 0 for r in results), quality_table(results)
    assert {r.name for r in results if not r.passed} == KNOWN_SELF_COLLIDING
    for source, clip in zip(real.SOURCES, clips, strict=True):
        if source.loop:
            assert clip.duration == pytest.approx(real.LOOP_SECONDS)
            assert clip.info["loop"]["cycles"] > 1
        elif source.trim is None:
            assert clip.duration > 9.0 and "loop" not in clip.info  # whole sessions
        else:  # from upstream's trim point on
            start, end = real_trim(source)
            assert clip.info["source_frames"] == [start, end] and "loop" not in clip.info
        assert clip.info["importer_version"] == IMPORTER_VERSION
    assert resolve_clip("real/laikago_spin").motion_type == "turn_left_in_place"


def test_the_manifest_holds_each_clips_provenance(in_built, shared_motions):
    manifest = json.loads((in_built / "manifest.json").read_text())
    assert manifest["name"] == "real" and manifest["num_clips"] == len(real.SOURCES)
    for entry in manifest["clips"]:
        source = entry["source"]
        assert (shared_motions / source["file"]).is_file()
        assert (shared_motions / source["licence_file"]).is_file()
        assert source["licence"].startswith(("CC BY-NC 4.0", "Apache-2.0"))
        assert len(source["sha256"]) == 64 and entry["importer_version"] == IMPORTER_VERSION
        for key in ("reach", "clearance", "settle", "separation", "lock_separation"):
            assert isinstance(entry[f"{key}_adjusted_frames"], int), key
        assert load_clip(in_built / entry["file"]).num_frames == entry["frames"]
    # The directory is a clip set by itself too, in the manifest's order.
    assert [c.name for c in load_clip_set(str(in_built))] == [s.name for s in real.SOURCES]


def test_a_second_build_is_a_no_op_and_a_changed_clip_is_rebuilt(
    real_home, shared_motions, tmp_path, monkeypatch, capsys
):
    home = tmp_path / "home"
    shutil.copytree(real_home, home)  # the session's build is shared: damage a copy
    monkeypatch.setenv("QUADMIMIC_HOME", str(home))
    monkeypatch.setenv(real.REAL_MOTIONS_ENV, str(shared_motions))
    in_built = home / "motions" / "real"
    before = {p.name: p.stat().st_mtime_ns for p in in_built.glob("*.npz")}
    assert real.real_status() == "built"
    assert main(["motions", "build", "real"]) == 0
    assert "up to date" in capsys.readouterr().out
    assert {p.name: p.stat().st_mtime_ns for p in in_built.glob("*.npz")} == before
    (in_built / "dog_pace.npz").write_bytes(b"damaged")
    assert real.real_status() == "stale"
    real.build_real()
    assert load_clip(in_built / "dog_pace.npz").name == "dog_pace"
    after = {p.name: p.stat().st_mtime_ns for p in in_built.glob("*.npz")}
    assert [n for n in before if after[n] != before[n]] == ["dog_pace.npz"]  # only it redone
    assert main(["motions", "check", "real"]) == (1 if KNOWN_SELF_COLLIDING else 0)
    assert f"{15 - len(KNOWN_SELF_COLLIDING)} of 15 clips passed" in capsys.readouterr().out
    assert os.environ[real.REAL_MOTIONS_ENV]  # the fixture's setting was used
