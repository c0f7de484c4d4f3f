"""The robustness experiment: its grid of disturbed evaluations, and `all` of the measured
presets left as it was."""

from __future__ import annotations

import pytest

from quadmimic.envs.config import ConfigError
from quadmimic.experiments.catalog import EXPERIMENTS, experiment_names
from quadmimic.experiments.cells import Cell, EvalJob, expand
from quadmimic.experiments.spec import Budget


def test_all_includes_robustness_only_where_its_cost_was_measured():
    assert "robustness" in experiment_names("all", "smoke")
    for preset in ("nightly", "findings", "findings-smoke", "paper"):
        names = experiment_names("all", preset)
        assert "robustness" not in names and len(names) == len(EXPERIMENTS) - 1
    assert len(expand("all", "nightly")) == 6 and len(expand("all", "findings")) == 24


def test_smoke_grid_is_the_corners_on_both_backends():
    cells = expand("robustness", "smoke")
    assert len(cells) == 2
    for cell in cells:
        points = {(j.backend, j.friction, j.push, j.latency_ms) for j in cell.evals}
        assert len(points) == len(cell.evals) == 2 * 2 * 2 * len({j.backend for j in cell.evals})
        assert {j.friction for j in cell.evals} == {0.3, 1.5}
        assert {j.push for j in cell.evals} == {0.0, 1.0}
        assert {j.latency_ms for j in cell.evals} == {0.0, 20.0}
    by_variant = {c.labels[0][1]: c for c in cells}
    assert not by_variant["ours"].config.task.randomization.enabled
    randomized = by_variant["randomized"].config.task.randomization
    assert randomized.friction_range == (0.4, 1.25) and randomized.com_offset_range is None


def test_the_full_grid_by_name_and_the_baseline_run_shared_with_diverse():
    (ours, randomized) = expand("robustness", "nightly")
    assert len(randomized.evals) == 3 * 3 * 3 * len({j.backend for j in randomized.evals})
    diverse = expand("diverse", "nightly")[0]
    assert ours.key == diverse.key  # the baseline is trained once for both


def test_undisturbed_tags_and_cell_json_stay_as_before():
    job = EvalJob("star", "smoke:random_mixed", 0.3, "mujoco", 1.0, 1)
    assert job.tag(4) == "star-mujoco-mu0.3-iter4"
    pushed = EvalJob("star", "smoke:random_mixed", 0.3, "mujoco", 1.0, 1, 0.5, 20.0)
    assert pushed.tag(4) == "star-mujoco-mu0.3-iter4-push0.5-lat20"
    cell = expand("friction_sweep", "smoke")[0]
    assert '"push"' not in cell.to_json() and Cell.from_json(cell.to_json()) == cell
    for cell in expand("robustness", "smoke"):
        assert Cell.from_json(cell.to_json()) == cell


def test_a_budget_grid_names_known_axes():
    with pytest.raises(ConfigError, match="unknown grid axes"):
        Budget(4, grid={"gravity": (9.8,)})
