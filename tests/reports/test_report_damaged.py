"""Damaged stored results never crash a report: each damaged file is left out and listed."""

from __future__ import annotations

import shutil
import zipfile

import pytest

from quadmimic.experiments.cells import expand
from quadmimic.reports.report import LAST_SKIPPED, build_report
from quadmimic.reports.results import Skipped, load_cells, presets_with_results

STAR = "star-mujoco-mu0.3-iter4"


@pytest.fixture()
def runs(smoke_home, tmp_path):
    """A copy of the smoke grid's runs without the bulky parts (policies, event files)."""
    root = tmp_path / "runs"
    shutil.copytree(
        smoke_home / "runs", root, ignore=shutil.ignore_patterns("*.zip", "tensorboard", "*.rrd")
    )
    return root


def _ours(root):
    (cell,) = [
        c for c in expand("friction_sweep", "smoke") if ("friction_sweep", "ours") in c.labels
    ]
    return root / cell.key


def _junk_zip(path):
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("time.npy", b"\x93NUMPY garbage")


DAMAGE = {
    "empty summary": (f"eval/{STAR}.json", lambda p: p.write_text("")),
    "summary a list": (f"eval/{STAR}.json", lambda p: p.write_text("[1, 2]")),
    "summary nested deep": (f"eval/{STAR}.json", lambda p: p.write_text("[" * 5000 + "]" * 5000)),
    "empty table": (f"eval/{STAR}.csv", lambda p: p.write_text("")),
    "binary table": (f"eval/{STAR}.csv", lambda p: p.write_bytes(b"\0\xff" * 50)),
    "table of other columns": (f"eval/{STAR}.csv", lambda p: p.write_text("a,b\n1,2\n")),
    "metrics of text": ("metrics.csv", lambda p: p.write_text("iteration,x\none,two\n")),
    "metrics of other columns": ("metrics.csv", lambda p: p.write_text("x,y\n1,2\n")),
    "status damaged": ("status.json", lambda p: p.write_text("{{{")),
    "checkpoints deleted": ("checkpoints", shutil.rmtree),
}


@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_a_damaged_stored_file_is_left_out_and_named(runs, kind):
    relative, damage = DAMAGE[kind]
    path = _ours(runs) / relative
    damage(path)
    skipped = Skipped()
    cells = load_cells("friction_sweep", "smoke", root=runs, skipped=skipped)
    assert [str(path)] == list(skipped), skipped
    ours = [c for c in cells if c.variant == "ours"]
    if relative.startswith("eval/"):
        assert STAR not in ours[0].evals and "final" in ours[0].evals
    elif relative == "metrics.csv":
        assert ours[0].metrics is None and ours[0].evals
    else:
        assert not ours  # the run itself cannot be read: left out whole


@pytest.mark.parametrize("write", [lambda p: p.write_bytes(b"PK\x03\x04 torn"), _junk_zip])
def test_a_damaged_rollout_is_not_shown_and_named(runs, write):
    (path,) = sorted((_ours(runs) / "recordings" / STAR).glob("*.npz"))
    write(path)
    (cell,) = [c for c in load_cells("friction_sweep", "smoke", root=runs) if c.variant == "ours"]
    assert cell.stored_rollout(STAR) is None and list(cell.skipped) == [str(path)]


def test_the_report_writes_what_it_can_and_lists_what_it_left_out(
    smoke_home, tmp_path, monkeypatch
):
    home = tmp_path / "home"
    shutil.copytree(smoke_home, home, ignore=shutil.ignore_patterns("*.zip", "tensorboard"))
    monkeypatch.setenv("QUADMIMIC_HOME", str(home))
    run = _ours(home / "runs")
    (run / f"eval/{STAR}.json").write_text("{")
    (run / "metrics.csv").write_text("x\n1\n")
    (rollout,) = sorted((run / "recordings" / "star-mujoco-mu1.5-iter4").glob("*.npz"))
    _junk_zip(rollout)
    path = build_report(["friction_sweep"], out_dir=tmp_path / "out")
    text = path.read_text()
    assert "## friction_sweep" in text and "## Left out" in text
    for damaged in (run / f"eval/{STAR}.json", run / "metrics.csv", rollout):
        assert str(damaged) in text and str(damaged) in LAST_SKIPPED


def test_the_main_job_is_reported_under_the_preset_it_ran(smoke_home, monkeypatch):
    # findings-smoke under the paper recipe names the very runs of smoke: the label is smoke.
    monkeypatch.setenv("QUADMIMIC_HOME", str(smoke_home))
    assert presets_with_results("friction_sweep", complete=True) == ["smoke"]
    assert presets_with_results("friction_sweep", recipe="tracking") == []
