from __future__ import annotations

import pytest

from quadmimic.envs.config import ConfigError
from quadmimic.experiments.catalog import EXPERIMENTS, PRESETS
from quadmimic.experiments.cells import Cell, expand


def test_friction_sweep_reuses_the_action_prior_runs():
    sweep = {c.key for c in expand("friction_sweep", "nightly")}
    prior = {c.key for c in expand("action_prior", "nightly")}
    assert sweep == prior and len(sweep) == 2


def test_all_trains_each_distinct_config_once_and_merges_evaluations():
    cells = expand("all", "nightly")
    keys = [c.key for c in cells]
    assert len(keys) == len(set(keys))
    # ours (shared by six experiments), current frame, action prior, uniform, prioritized,
    # and ours trained on PyBullet.
    assert len(cells) == 6
    ours = next(c for c in cells if ("diverse", "ours") in c.labels)
    assert {e for e, _ in ours.labels} == set(EXPERIMENTS)
    assert {j.evaluation for j in ours.evals} >= {"train", "multi_jump", "star", "validation"}


def test_seeds_and_frictions_expand_the_grid():
    cells = expand("friction_sweep", "smoke", seeds=3, frictions=(0.2, 0.4))
    assert len(cells) == 6
    assert sorted({c.seed for c in cells}) == [0, 1, 2]
    assert {j.friction for c in cells for j in c.evals} == {0.2, 0.4}


def test_preset_budget_and_clip_roles_reach_the_config():
    (cell, *_) = expand("diverse", "smoke")
    smoke = PRESETS["smoke"]
    assert cell.config.iterations == smoke.iterations
    assert cell.config.clips == smoke.clip_set("train")
    assert cell.config.num_envs == 8


def test_cell_json_round_trip():
    for cell in expand("all", "smoke"):
        assert Cell.from_json(cell.to_json()) == cell


def test_unknown_names_are_config_errors():
    with pytest.raises(ConfigError, match="known: obs_window"):
        expand("fricton_sweep", "smoke")
    with pytest.raises(ConfigError, match="unknown preset"):
        expand("ams", "huge")


def test_grid_enqueues_the_longest_cell_first_and_keeps_the_rest_in_order(tmp_path):
    import optuna

    from quadmimic.experiments.grid import KEY_ATTR, create_grid
    from quadmimic.experiments.queue import open_storage

    cells = expand("all", "nightly", 1)
    storage = open_storage(f"sqlite:///{tmp_path / 'registry.db'}")
    study = create_grid(storage, "g", cells)
    waiting = study.get_trials(states=(optuna.trial.TrialState.WAITING,))
    keys = [t.user_attrs[KEY_ATTR] for t in waiting]
    pybullet = [c.key for c in cells if c.config.backend == "pybullet"]
    assert len(pybullet) == 1 and keys[0] == pybullet[0]
    assert keys[1:] == [c.key for c in cells if c.config.backend != "pybullet"]
    create_grid(storage, "g", cells)  # registering again adds nothing
    assert len(study.get_trials()) == len(cells)


def test_diverse_evaluates_on_the_real_set_under_every_preset_without_new_hashes():
    for name in PRESETS:
        (cell,) = [c for c in expand("diverse", name) if c.seed == 0]
        real = [job for job in cell.evals if job.evaluation == "real"]
        assert [job.clips for job in real] == ["real"]
        # The training run is the one it was: evaluations are not part of the config.
        assert cell.key == next(c.key for c in expand("action_prior", name) if c.seed == 0)


def test_a_cell_without_the_real_files_skips_only_that_evaluation(tmp_path, monkeypatch):
    from quadmimic.assets.motions.real import RealMotionsMissing
    from quadmimic.experiments import cells

    done = []

    def evaluate(run, clips, tag, **_):
        if clips == "real":
            raise RealMotionsMissing("dataset 'real' needs the real motion files")
        done.append(tag)

    monkeypatch.setattr(cells, "train_to_finish", lambda *a, **k: False)
    monkeypatch.setattr(cells, "checkpoint_for", lambda *a: 4)
    monkeypatch.setattr(cells, "evaluate_run", evaluate)
    (cell,) = expand("diverse", "smoke")
    result = cells.run_cell(cell, tmp_path)
    assert result["evaluated"] == done and len(done) == len(cell.evals) - 1
    assert [s.split(":")[0] for s in result["skipped"]] == ["real-mujoco-mutrain-iter4"]
