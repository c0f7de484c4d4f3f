"""``bench zoo``, ``bench eval --policy zoo:NAME`` and ``bench demo``, in-process."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from quadmimic.assets.policies import zoo_root
from quadmimic.assets.storage import data_home
from quadmimic.benchmark.cli import main

pytest.importorskip("onnxruntime")


def test_zoo_list_names_every_policy_with_its_summary(capsys):
    assert main(["zoo", "list"]) == 0
    out = capsys.readouterr().out
    assert "zoo:tracking" in out and "zoo:paper" in out
    assert "validation clips" in out and "MODEL_CARD.md" in out
    assert main(["zoo", "list", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert listed["paper"]["recipe"] == "paper"


def test_an_unknown_zoo_name_is_one_line_naming_the_zoo(capsys):
    for argv in (["eval", "--policy", "zoo:nope"], ["demo", "--policy", "nope"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "no zoo policy 'nope'" in err and "tracking" in err and len(err.splitlines()) == 1


def test_eval_of_a_zoo_policy_writes_into_the_data_directory(capsys):
    before = sorted(p.name for p in zoo_root().rglob("*"))
    assert main(["eval", "--policy", "zoo:paper", "--clips", "trot", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["motion_type"] for r in rows] == ["trot", "all"]
    copy = data_home() / "zoo" / "paper"
    shipped = zoo_root() / "paper" / "policy.onnx"
    assert (copy / "policy.onnx").read_bytes() == shipped.read_bytes()
    assert any((copy / "eval").glob("trot-*-onnx-iter*.csv"))
    assert sorted(p.name for p in zoo_root().rglob("*")) == before  # the package untouched


@pytest.mark.slow  # ~30 s on one loaded core: three clips evaluated, recorded, a page built
def test_demo_writes_verified_recordings_and_a_page(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--policy", "paper", "-o", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    names = {c["clip"] for c in result["clips"]}
    assert {"star_000", "random_mixed_000"} <= names
    assert (out / "report.html").is_file() and (out / "viewer" / "index.html").is_file()
    page = (out / "report.html").read_text()
    assert page.count('class="replay"') == len(result["recordings"]) == len(names)
    for recording in result["recordings"]:
        assert recording.endswith(".rrd") and Path(recording).is_file()
    rerun = shutil.which("rerun")
    if rerun is None:
        pytest.skip("no rerun CLI to verify the recordings with")
    check = subprocess.run(
        [rerun, "rrd", "verify", *result["recordings"]], capture_output=True, text=True
    )
    assert check.returncode == 0, check.stderr


def test_zoo_card_refuses_bad_training_facts_before_evaluating(tmp_path, capsys):
    folder = tmp_path / "export"
    folder.mkdir()
    for name in ("policy.onnx", "policy.json"):
        shutil.copy(zoo_root() / "paper" / name, folder / name)
    facts = tmp_path / "facts.json"
    facts.write_text(
        json.dumps({"command": "bench train", "wall_s": "long", "machine": "m", "date": "d"})
    )
    assert main(["zoo", "card", str(folder), "--training", str(facts)]) == 2
    err = capsys.readouterr().err
    assert str(facts) in err and "wall_s" in err and len(err.splitlines()) == 1
    assert sorted(p.name for p in folder.iterdir()) == ["policy.json", "policy.onnx"]
