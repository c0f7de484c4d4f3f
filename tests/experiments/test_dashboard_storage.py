"""optuna-dashboard can browse the registry: read through optuna's public storage API the
way the dashboard reads it (``RDBStorage`` on the data directory's SQLite file, every study,
each trial's state, values, params and user attributes, all JSON-serialisable)."""

from __future__ import annotations

import json

import optuna
from optuna.trial import TrialState

from quadmimic.experiments.grid import KEY_ATTR, SUMMARY_ATTR, RunRequest, run


def test_the_registry_reads_as_optuna_dashboard_reads_it(tmp_path, monkeypatch):
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path))
    run(RunRequest("friction_sweep", "smoke"))
    # The dashboard's command line: optuna-dashboard sqlite:///$QUADMIMIC_HOME/registry.db
    storage = optuna.storages.RDBStorage(f"sqlite:///{tmp_path / 'registry.db'}")
    studies = optuna.get_all_studies(storage)
    name = "quadmimic/friction_sweep/smoke/seeds1/mujoco"
    grid = next(s for s in studies if s.study_name == name)
    assert grid.direction == optuna.study.StudyDirection.MAXIMIZE
    trials = grid.get_trials()
    assert len(trials) == 2 and all(t.state == TrialState.COMPLETE for t in trials)
    for trial in trials:
        assert trial.values and 0.0 <= trial.values[0] <= 1.0  # the survived share
        assert trial.user_attrs[KEY_ATTR] and trial.user_attrs["host"]
        assert trial.user_attrs[SUMMARY_ATTR]["eval/clips"] == 5
        json.dumps(trial.user_attrs)  # the dashboard sends them to the browser as JSON
        json.dumps(trial.params)
    json.dumps(grid.user_attrs)
