from __future__ import annotations

import json
import re
import shutil

import pytest

from quadmimic.agents.run_dir import RunError
from quadmimic.benchmark.cli import main
from quadmimic.experiments.grid import RunRequest, run
from quadmimic.reports.report import build_report
from quadmimic.reports.rerun_rollout import write_recordings
from tests.conftest import SMOKE_RESULT


@pytest.fixture(scope="module")
def friction_sweep_smoke(smoke_home, tmp_path_factory):
    """The session's smoke grid (its first ``run``, with the CLI's hook: each cell's stored
    rollouts become Rerun recordings), copied, and the same request run again on the copy."""
    first = json.loads((smoke_home.parent / SMOKE_RESULT).read_text())
    home = tmp_path_factory.mktemp("home") / "home"
    shutil.copytree(smoke_home, home, ignore=shutil.ignore_patterns("reports"))
    with pytest.MonkeyPatch.context() as patch:  # module scope: the autouse home is per test
        patch.setenv("QUADMIMIC_HOME", str(home))
        second = run(RunRequest("friction_sweep", "smoke"), after_cell=write_recordings)
        yield home, first, second


def test_second_run_reuses_the_trained_runs(friction_sweep_smoke):
    _, first, second = friction_sweep_smoke
    assert first["trained"] == 2 and first["state"]["cells_done"] == 2
    assert second["trained"] == 0 and second["cells"] == 2


def test_report_has_claims_figures_and_recordings(friction_sweep_smoke, monkeypatch):
    home, _, _ = friction_sweep_smoke
    monkeypatch.setenv("QUADMIMIC_HOME", str(home))
    path = build_report(["friction_sweep"], out_dir=home / "report")
    text = path.read_text()
    assert "## friction_sweep" in text
    assert "**paper:**" in text and "**here:**" in text
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text)
    assert figures
    for figure in figures:
        data = (path.parent / figure).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5_000
    recordings = re.findall(r"\(([^)]+\.rrd)\)", text)
    assert len(recordings) == 6  # two variants × three frictions
    assert all((path.parent / r).exists() for r in recordings)
    assert "| 0.3 |" in text and "| 1.5 |" in text


def test_report_without_results_says_what_to_run(tmp_path, monkeypatch):
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path))
    with pytest.raises(RunError, match="bench run friction_sweep"):
        build_report(["all"], out_dir=tmp_path / "r")


def test_cli_list_and_errors(capsys):
    assert main(["list"]) == 0
    assert "friction_sweep" in capsys.readouterr().out
    assert main(["run", "friction_swep"]) == 2
    assert "unknown experiment" in capsys.readouterr().err
    assert main(["run", "ams", "--preset", "huge"]) == 2
    assert main(["run", "friction_sweep", "--frictions", "0.3,abc"]) == 2


def test_star_evaluations_keep_one_per_friction_preferring_explicit_and_latest():
    from types import SimpleNamespace

    from quadmimic.reports.report import _star_tags

    meta = {
        # The robustness grid's evaluations of the same run are not the friction sweep's.
        "star-mujoco-mu0.3-iter300-push0.5-lat0": {
            "friction": 0.3,
            "checkpoint": 300,
            "push": 0.5,
            "latency_ms": 0.0,
        },
        "star-pybullet-mu1.5-iter300": {"friction": 1.5, "checkpoint": 300, "backend": "pybullet"},
        "star-mujoco-mutrain-iter300": {"friction": 0.8, "checkpoint": 300},
        "star-mujoco-mu0.8-iter300": {"friction": 0.8, "checkpoint": 300},
        "star-mujoco-mu1.5-iter60": {"friction": 1.5, "checkpoint": 60},
        "star-mujoco-mu1.5-iter300": {"friction": 1.5, "checkpoint": 300},
        "star-mujoco-mu0.3-iter300": {"friction": 0.3, "checkpoint": 300},
        "train-mujoco-mutrain-iter300": {"friction": 0.8, "checkpoint": 300},
    }
    tags = [tag for tag, _ in _star_tags(SimpleNamespace(meta=meta, backend="mujoco"))]
    assert tags == [
        "star-mujoco-mu0.3-iter300",
        "star-mujoco-mu0.8-iter300",
        "star-mujoco-mu1.5-iter300",
    ]


def test_every_report_summary_kind_of_the_spec_has_a_writer():
    from quadmimic.experiments.catalog import EXPERIMENTS
    from quadmimic.experiments.spec import REPORT_SUMMARIES, ReportSpec
    from quadmimic.reports.report import SUMMARIES

    assert set(SUMMARIES) == set(REPORT_SUMMARIES)
    assert {e.report.summary for e in EXPERIMENTS.values()} <= set(SUMMARIES)
    with pytest.raises(ValueError, match="report summary 'fancy'"):
        ReportSpec(summary="fancy")
