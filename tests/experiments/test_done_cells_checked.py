"""A cell the registry marks done is done only while its run still has its artifacts: a run
whose checkpoints or evaluations were deleted is queued again, not reported as done."""

from __future__ import annotations

import json
import shutil

import optuna
import pytest

from quadmimic.experiments.cells import expand, missing_artifacts
from quadmimic.experiments.grid import KEY_ATTR, create_grid, grid_state
from quadmimic.experiments.queue import open_storage


def _fake_run(root, cell):
    """The files a finished, evaluated cell leaves (contents do not matter here)."""
    run = root / cell.key
    (run / "checkpoints" / f"iter_{cell.config.iterations:06d}").mkdir(parents=True)
    (run / "eval").mkdir()
    (run / "config.json").write_text("{}")
    (run / "status.json").write_text(json.dumps({"state": "finished"}))
    for job in cell.evals:
        tag = job.tag(cell.config.iterations)
        (run / "eval" / f"{tag}.json").write_text("{}")
        (run / "eval" / f"{tag}.csv").write_text("clip\n")
    return run


@pytest.fixture()
def done_grid(tmp_path):
    cells = expand("friction_sweep", "smoke")
    root = tmp_path / "runs"
    for cell in cells:
        _fake_run(root, cell)
    storage = open_storage(f"sqlite:///{tmp_path / 'registry.db'}")
    study = create_grid(storage, "g", cells, root)
    while (trial := _claim(study)) is not None:
        study.tell(trial, 1.0)
    assert grid_state(study)["cells_done"] == len(cells)
    return storage, cells, root, study


def _claim(study):
    waiting = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.WAITING,))
    return study.ask() if waiting else None


def test_a_complete_run_lacks_nothing(done_grid):
    _, cells, root, _ = done_grid
    assert [missing_artifacts(c, root) for c in cells] == [None] * len(cells)


@pytest.mark.parametrize(
    "damage, said",
    [
        (lambda run: shutil.rmtree(run / "eval"), "evaluation"),
        (lambda run: shutil.rmtree(run / "checkpoints"), "no checkpoint"),
        (lambda run: (run / "status.json").write_text("{"), "not valid JSON"),
        (lambda run: shutil.rmtree(run), "no run directory"),
    ],
)
def test_a_done_cell_that_lost_an_artifact_is_queued_again(done_grid, damage, said):
    storage, cells, root, study = done_grid
    damage(root / cells[0].key)
    assert said in missing_artifacts(cells[0], root)
    logged = []
    create_grid(storage, "g", cells, root, log=logged.append)
    waiting = study.get_trials(states=(optuna.trial.TrialState.WAITING,))
    assert [t.user_attrs[KEY_ATTR] for t in waiting] == [cells[0].key]
    assert grid_state(study)["cells_done"] == len(cells) - 1  # not done until it runs again
    assert len(logged) == 1 and cells[0].key in logged[0] and "queued again" in logged[0]
    create_grid(storage, "g", cells, root, log=logged.append)  # queued once, not twice
    assert len(study.get_trials(states=(optuna.trial.TrialState.WAITING,))) == 1


def test_a_failed_retry_leaves_the_cell_not_done(done_grid):
    storage, cells, root, study = done_grid
    shutil.rmtree(root / cells[0].key / "checkpoints")
    create_grid(storage, "g", cells, root, log=lambda _: None)
    study.tell(study.ask(), state=optuna.trial.TrialState.FAIL)
    assert grid_state(study)["cells_done"] == len(cells) - 1
