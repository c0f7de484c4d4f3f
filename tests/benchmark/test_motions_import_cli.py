from __future__ import annotations

import argparse
import json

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


def test_a_looping_clip_imports_to_a_duration_without_a_format(shared_motions, tmp_path, capsys):
    out = tmp_path / "pace.npz"
    source = shared_motions / "laikago_clips" / "dog_pace.txt"
    assert main(["motions", "import", str(source), "--duration", "10", "-o", str(out)]) == 0
    clip = load_clip(out)
    assert clip.duration == pytest.approx(10.0) and clip.info["source_format"] == "motion-imitation"
    printed = capsys.readouterr().out
    assert "16 cycles of 0.63 s" in printed and "frames adjusted to stay within reach" in printed
    assert f"{clip.info['reach_adjusted_frames']} of 601 frames" in printed


def test_loop_options_on_a_clip_that_does_not_loop_are_one_line(shared_motions, tmp_path, capsys):
    data = json.loads((shared_motions / "laikago_clips" / "dog_trot.txt").read_text())
    data["LoopMode"] = "Clamp"
    clamped = tmp_path / "clamped.txt"
    clamped.write_text(json.dumps(data))
    out = tmp_path / "x.npz"
    assert main(["motions", "import", str(clamped), "--cycles", "3", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "does not loop" in err and err.count("\n") == 0 and not out.exists()
    with pytest.raises(SystemExit):  # argparse: both, or a bad count
        main(["motions", "import", str(clamped), "--cycles", "2", "--duration", "3", "-o", "y"])
    with pytest.raises(SystemExit):
        main(["motions", "import", str(clamped), "--duration", "nan", "-o", "y"])


def test_the_deepmimic_walk_named_as_motion_imitation_says_which_it_is(tmp_path, capsys):
    pybullet_data = pytest.importorskip("pybullet_data")
    walk = f"{pybullet_data.getDataPath()}/data/motions/laikago_walk.txt"
    args = ["motions", "import", walk, "--format", "motion-imitation", "-o", str(tmp_path / "w")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "missing key 'FrameDuration'" in err and "--format deepmimic" in err
    assert err.count("\n") == 0
