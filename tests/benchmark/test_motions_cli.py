"""``bench motions build / check / table / list`` (on the 5-clip smoke dataset)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

from quadmimic.assets.motions.builtin import trot_clip
from quadmimic.assets.motions.clip import MotionClip, save_clip
from quadmimic.benchmark.cli import main


def test_build_then_up_to_date(capsys):
    assert main(["motions", "build", "smoke"]) == 0
    assert "smoke: built, 5 clips in " in capsys.readouterr().out
    assert main(["motions", "build", "smoke"]) == 0
    assert "smoke: up to date, 5 clips" in capsys.readouterr().out
    assert main(["motions", "build", "smoke", "--force"]) == 0
    assert "smoke: built" in capsys.readouterr().out


def test_check_passes_a_dataset_and_reports_a_failing_clip(tmp_path, capsys):
    assert main(["motions", "check", "smoke"]) == 0
    out = capsys.readouterr().out
    assert "5 of 5 clips passed" in out and "FAIL" not in out
    good = trot_clip(duration=1.0)
    sunk = MotionClip(
        "sunk_trot", "trot", good.fps, good.root_pos - [0.0, 0.0, 0.03], good.root_quat,
        good.joint_pos,
    )  # fmt: skip
    save_clip(sunk, tmp_path / "sunk.npz")
    save_clip(good, tmp_path / "good.npz")
    code = main(["motions", "check", str(tmp_path), "smoke"])
    captured = capsys.readouterr()
    assert code == 1
    assert "6 of 7 clips passed" in captured.out
    assert "sunk_trot:" in captured.out and "ground penetration 30.0 mm" in captured.out
    assert "1 of 7 clips failed: sunk_trot" in captured.err


def test_check_json(capsys):
    assert main(["motions", "check", "smoke", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows][:2] == ["trot_000", "jump_000"]
    assert all(r["passed"] and r["joint_bound_violation"] == 0.0 for r in rows)


def test_table_and_list(capsys):
    assert main(["motions", "list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in ("paper", "validation", "nightly", "smoke"))
    assert "missing" in out
    assert main(["motions", "table", "smoke", "--markdown"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("| Motion Type | Number of Clips |")
    assert "| Trot | 1 |" in out and "| Pace | 0 |" in out and "| Total | 5 |" in out
    assert main(["motions", "list"]) == 0
    assert "smoke           5 built" in capsys.readouterr().out


def test_bad_names_and_paths_are_user_errors(tmp_path, capsys):
    assert main(["motions", "build", "nope"]) == 2
    err = capsys.readouterr().err
    known = "paper, validation, nightly, findings, smoke"
    assert f"bench: error: unknown dataset 'nope' (known: {known})" in err
    assert main(["motions", "check", str(tmp_path / "missing.npz")]) == 2
    assert "neither a dataset" in capsys.readouterr().err
    (tmp_path / "notes.npz").write_text("not a clip")
    assert main(["motions", "table", str(tmp_path)]) == 2
    assert "not a quadmimic clip file" in capsys.readouterr().err


def test_console_script_builds(tmp_path):
    exe = shutil.which("bench") or f"{sys.executable} -m quadmimic.benchmark.cli"
    env = {**os.environ, "QUADMIMIC_HOME": str(tmp_path)}
    out = subprocess.run(
        [*exe.split(), "motions", "build", "smoke"],
        capture_output=True, text=True, env=env, timeout=300, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "motions" / "smoke" / "manifest.json").is_file()


def test_replay_of_standing_is_clean_and_of_a_sagging_calf_is_not(tmp_path, capsys, shared_motions):
    from quadmimic.assets.motions.clip import save_clip
    from quadmimic.assets.motions.importers import import_motion
    from quadmimic.assets.motions.retarget import RetargetConfig

    assert main(["motions", "replay", "stand", "--seconds", "1", "--starts", "0"]) == 0
    out = capsys.readouterr().out
    assert "1 of 1 windows clean" in out
    # dog_walk00's first 1.5 s retargeted as importer version 2 did: its hind calves sag
    # onto the floor within a few control steps.
    path = shared_motions / "dog_keypoints" / "dog_walk00_joint_pos.txt"
    old = import_motion(path, trim=(0, 90), config=RetargetConfig(geom_clearance=-1.0))
    save_clip(old, tmp_path / "old.npz")
    assert main(["motions", "replay", str(tmp_path / "old.npz"), "--standing"]) == 1
    out = capsys.readouterr().out
    assert "contact at 0." in out and "0 of 1 standing segments clean" in out
    # As retargeted now (feet under the hips where the dog holds still, and a pose that
    # settles clear on the servos) it stands through its whole standing segment.
    save_clip(import_motion(path, trim=(0, 90)), tmp_path / "new.npz")
    assert main(["motions", "replay", str(tmp_path / "new.npz"), "--standing"]) == 0
    assert "1 of 1 standing segments clean" in capsys.readouterr().out
