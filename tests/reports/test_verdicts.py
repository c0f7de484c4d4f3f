"""The findings machinery end to end at smoke budgets, and the metrics behind the verdicts."""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.assets.motions.clipsets import load_clip_set
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.experiments.catalog import EXPERIMENTS, experiment_names
from quadmimic.experiments.grid import RunRequest, run
from quadmimic.reports.report import build_report
from quadmimic.reports.verdicts import height_error

VERDICTS = ("**reproduced**", "**contradicted**", "inconclusive")
# The findings-smoke grid is 16 cells (8 configs x 2 seeds, PyBullet's 2x2 included): minutes
# of training on 2 cores, so its end-to-end checks run nightly; `.ci/run` keeps the smoke grid
# of every experiment and its report.
SLOW_GRID = pytest.mark.slow


@pytest.fixture(scope="module")
def findings_smoke(tmp_path_factory):
    home = tmp_path_factory.mktemp("home")
    with pytest.MonkeyPatch.context() as patch:  # module scope: the autouse home is per test
        patch.setenv("QUADMIMIC_HOME", str(home))
        result = run(RunRequest("all", "findings-smoke", seeds=2))
        path = build_report(["all"], out_dir=home / "report", preset_name="findings-smoke")
        yield result, path.read_text()


def _verdict_rows(text: str) -> list[list[str]]:
    lines = text.split("## Verdicts", 1)[1].split("\n## ", 1)[0].splitlines()
    rows = [line for line in lines if line.startswith("| ") and not line.startswith("| finding")]
    return [[cell.strip() for cell in row.strip("|").split(" | ")] for row in rows]


@SLOW_GRID
def test_the_findings_grid_trains_every_cell_on_the_presets_recipe(findings_smoke):
    result, _ = findings_smoke
    # obs_window 2 variants, the findings set 4 (ours shared by four experiments),
    # sim2sim 1 variant on 2 engines: 8 configs, 2 seeds each.
    assert result["cells"] == 16 and result["state"]["cells_done"] == 16
    assert result["grid"].endswith("/recipe-tracking")


@SLOW_GRID
def test_the_report_opens_with_one_verdict_per_finding(findings_smoke):
    _, text = findings_smoke
    assert text.index("## Verdicts") < text.index("## obs_window")
    assert "Training recipe: `tracking`" in text.splitlines()[2]
    rows = _verdict_rows(text)
    expected = [f"{e.name}: {f.name}" for e in EXPERIMENTS.values() for f in e.findings]
    assert [row[0] for row in rows] == expected
    # Every experiment decides a finding, but robustness (a grid read off its heat maps).
    assert {name.split(":")[0] for name in expected} == set(EXPERIMENTS) - {"robustness"}
    for row in rows:
        assert len(row) == 7, row
        assert row[6].startswith(VERDICTS), row
        assert row[5].startswith(("4 it × 8 envs", "2 it × 8 envs")), row
        if "sim2sim" in row[0]:
            assert row[4] == "4 runs (2 engines)"
        elif "diverse" in row[0]:
            assert row[4] == "2"
        else:  # two variants, two seeds each: Welch's interval exists
            assert row[4] == "2 vs 2" and " ± " in row[3], row


@SLOW_GRID
def test_every_section_follows_with_its_seeds(findings_smoke):
    _, text = findings_smoke
    # robustness is not in the findings-smoke `all` (tests/experiments/test_robustness.py).
    assert text.count("2 seed(s) per variant") == len(experiment_names("all", "findings-smoke"))


@SLOW_GRID
def test_sim2sim_is_a_two_by_two_matrix_over_seeds(findings_smoke):
    _, text = findings_smoke
    section = text.split("## sim2sim", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith(("| mujoco", "| pybullet"))]
    pairs = {tuple(cell.strip() for cell in row.strip("|").split("|")[:2]) for row in rows}
    assert len(rows) == 4 and len(pairs) == 4
    assert all(" ± " in row for row in rows)


def test_height_error_counts_an_early_end_as_lying_on_the_ground():
    clip = load_clip_set("smoke:jump")[0]
    motions = MotionLibrary([clip])
    dt = 0.02
    times = np.arange(1, int(motions.duration[0] / dt + 0.5) + 1) * dt
    state = motions.query(np.zeros(len(times), int), times)
    rollout = {
        "clip": clip.name,
        "time": times,
        "base_pos": state.base_pos,
        "base_quat": state.base_quat,
        "joint_pos": state.joint_pos,
    }
    assert height_error(rollout, motions) < 1e-6  # the reference itself tracks perfectly
    half = len(times) // 2
    early = {k: (v[:half] if isinstance(v, np.ndarray) else v) for k, v in rollout.items()}
    expected = state.com[half:, 2].sum() / len(times)
    assert height_error(early, motions) == pytest.approx(expected, rel=1e-3)
