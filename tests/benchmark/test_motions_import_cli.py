from __future__ import annotations

import argparse

import pytest

from quadmimic.assets.motions import quality
from quadmimic.assets.motions.builtin import trot_clip
from quadmimic.assets.motions.clip import ClipFormatError, load_clip, save_clip
from quadmimic.assets.motions.clipsets import resolve_clip
from quadmimic.benchmark import motions_import_cli
from quadmimic.benchmark.cli import main


def test_register_adds_import_and_show_to_a_bare_parser():
    parser = argparse.ArgumentParser()
    motions_import_cli.register(parser.add_subparsers(dest="cmd"))
    args = parser.parse_args(
        ["import", "f.txt", "--format", "dog-keypoints", "--trim", "90:", "-o", "x.npz"]
    )
    assert args.trim == (90, None) and args.type == "imported" and args.robot is None
    assert parser.parse_args(["show", "c.npz", "-o", "c.rrd"]).no_meshes is False
    with pytest.raises(SystemExit):
        parser.parse_args(["import", "f.txt", "--format", "bvh", "-o", "x.npz"])
    with pytest.raises(SystemExit):
        parser.parse_args(
            ["import", "f.txt", "--format", "dog-keypoints", "--trim", "x", "-o", "y"]
        )


def test_import_writes_a_checked_clip(shared_motions, tmp_path, capsys):
    source = shared_motions / "dog_keypoints" / "dog_trot_joint_pos.txt"
    out = tmp_path / "trot.npz"
    options = ["--format", "dog-keypoints", "--type", "trot", "--name", "dog_trot_a1", "-o"]
    code = main(["motions", "import", str(source), *options, str(out)])
    assert code == 0
    clip = load_clip(out)
    assert clip.name == "dog_trot_a1" and clip.motion_type == "trot"
    printed = capsys.readouterr().out
    assert "1 of 1 clips passed" in printed and str(out) in printed


def test_a_failing_import_is_written_and_exits_1(shared_motions, tmp_path, capsys, monkeypatch):
    strict = quality.QualityThresholds(max_joint_speed=1.0)
    real = quality.check_clip
    monkeypatch.setattr(quality, "check_clip", lambda clip: real(clip, strict))
    source = shared_motions / "laikago_clips" / "dog_trot.txt"
    out = tmp_path / "trot.npz"
    options = ["--format", "motion-imitation", "--robot", "laikago", "-o"]
    code = main(["motions", "import", str(source), *options, str(out)])
    assert code == 1 and out.is_file()  # never dropped silently
    captured = capsys.readouterr()
    assert "FAIL" in captured.out and "joint speed" in captured.err


def test_a_wrong_format_is_a_one_line_error(shared_motions, tmp_path, capsys):
    source = shared_motions / "laikago_clips" / "hopturn.txt"
    code = main(
        [
            "motions",
            "import",
            str(source),
            "--format",
            "dog-keypoints",
            "-o",
            str(tmp_path / "x.npz"),
        ]
    )
    assert code == 2
    assert "looks like JSON" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


def test_show_writes_a_recording(tmp_path, capsys):
    clip_path = save_clip(trot_clip(duration=0.5), tmp_path / "trot.npz")
    out = tmp_path / "trot.rrd"
    assert main(["motions", "show", str(clip_path), "-o", str(out), "--no-meshes"]) == 0
    assert out.stat().st_size > 0 and "rerun" in capsys.readouterr().out
    assert main(["motions", "show", str(tmp_path / "none.npz"), "-o", str(out)]) == 2
    with pytest.raises(ClipFormatError, match="no such clip file"):
        resolve_clip("nodataset/clip")


def test_show_finds_a_clip_of_a_built_dataset(tmp_path):
    from quadmimic.assets.motions import datasets

    datasets.build_dataset("smoke")
    first = datasets.clip_files("smoke", build=False)[0]
    assert resolve_clip(f"smoke/{first.stem}").name == load_clip(first).name
    with pytest.raises(ClipFormatError, match="no clip named 'nope'"):
        resolve_clip("smoke/nope")
    out = tmp_path / "smoke.rrd"
    assert main(["motions", "show", f"smoke/{first.stem}", "-o", str(out), "--no-meshes"]) == 0
