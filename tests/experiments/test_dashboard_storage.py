"""optuna-dashboard can browse the registry: read through optuna's public storage API the
way the dashboard (0.21) reads it: ``RDBStorage`` on the data directory's SQLite file, its
``get_all_studies``, ``get_all_trials`` and ``get_best_trial`` by study id, and each trial's state,
values, params and user attributes, which it sends to the browser as JSON."""

from __future__ import annotations

import json
import shutil

import optuna
from optuna.trial import TrialState

from quadmimic.experiments.grid import KEY_ATTR, SUMMARY_ATTR


def test_the_registry_reads_as_optuna_dashboard_reads_it(smoke_home, tmp_path):
    # The session's friction_sweep smoke grid (tests/conftest.py), its registry copied: the
    # dashboard's storage may write (schema checks), and the session's is read-only.
    shutil.copy(smoke_home / "registry.db", tmp_path / "registry.db")
    # The dashboard's command line: optuna-dashboard sqlite:///$QUADMIMIC_HOME/registry.db
    storage = optuna.storages.RDBStorage(f"sqlite:///{tmp_path / 'registry.db'}")
    name = "quadmimic/friction_sweep/smoke/seeds1/mujoco"
    grid = next(s for s in storage.get_all_studies() if s.study_name == name)
    assert grid.directions == [optuna.study.StudyDirection.MAXIMIZE]
    study_id = storage.get_study_id_from_name(name)
    trials = storage.get_all_trials(study_id)
    assert len(trials) == 2 and all(t.state == TrialState.COMPLETE for t in trials)
    best = storage.get_best_trial(study_id)
    assert best.values[0] == max(t.values[0] for t in trials)
    for trial in trials:
        assert trial.values and 0.0 <= trial.values[0] <= 1.0  # the survived share
        assert trial.user_attrs[KEY_ATTR] and trial.user_attrs["host"]
        assert trial.user_attrs[SUMMARY_ATTR]["eval/clips"] == 5
        json.dumps(trial.user_attrs)  # the dashboard sends them to the browser as JSON
        json.dumps(trial.params)
    json.dumps(grid.user_attrs)
