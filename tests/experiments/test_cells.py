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
    # robustness is not in the nightly `all` (tests/experiments/test_robustness.py).
    assert {e for e, _ in ours.labels} == set(EXPERIMENTS) - {"robustness"}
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
        real = [job for job in cell.evals if job.evaluation.startswith("real")]
        assert [job.clips for job in real] == ["real_train", "real_heldout"]
        # The training run is the one it was: evaluations are not part of the config.
        assert cell.key == next(c.key for c in expand("action_prior", name) if c.seed == 0)


def test_a_cell_without_the_real_files_skips_only_that_evaluation(tmp_path, monkeypatch):
    from quadmimic.assets.motions.real import RealMotionsMissing
    from quadmimic.experiments import cells

    done = []

    def evaluate(run, clips, tag, **_):
        if clips.startswith("real"):
            raise RealMotionsMissing("dataset 'real' needs the real motion files")
        done.append(tag)

    from quadmimic.agents import eval_run, trainer

    monkeypatch.setattr(trainer, "train_to_finish", lambda *a, **k: False)
    monkeypatch.setattr(cells, "checkpoint_for", lambda *a: 4)
    monkeypatch.setattr(eval_run, "evaluate_run", evaluate)
    (cell,) = expand("diverse", "smoke")
    result = cells.run_cell(cell, tmp_path)
    assert result["evaluated"] == done and len(done) == len(cell.evals) - 2
    assert [s.split(":")[0] for s in result["skipped"]] == [
        "real_train-mujoco-mutrain-iter4",
        "real_heldout-mujoco-mutrain-iter4",
    ]


def test_presets_without_budgets_keep_their_cells_and_grid_names():
    from quadmimic.experiments.grid import RunRequest, grid_name

    # The nightly grid's run directories as they were before per-experiment budgets.
    assert sorted(c.key for c in expand("all", "nightly")) == [
        "148e24127adaac1d",
        "4842963057d24dfe",
        "4c9ec19588949900",
        "97bb70e005c74b3f",
        "a1a9ed604a2f543b",
        "bbcdf035726306b6",
    ]
    for name in ("smoke", "nightly", "paper"):
        assert PRESETS[name].recipe == "paper"
        # smoke's one budget is robustness's smaller evaluation grid, at the preset's budget.
        budgets = dict(PRESETS[name].budgets)
        assert set(budgets) <= {"robustness"}
        for budget in budgets.values():
            assert budget.iterations == PRESETS[name].iterations
            assert not budget.clips and not budget.overrides and budget.grid
        assert RunRequest("all", name).recipe == "paper"
    assert grid_name("all", "nightly", 1, "mujoco") == "quadmimic/all/nightly/seeds1/mujoco"


def test_findings_preset_budgets_seeds_and_shared_cells():
    cells = expand("all", "findings")
    assert len(cells) == 24  # obs_window 2, the findings set 4, sim2sim 2 engines; × 3 seeds
    assert {c.config.recipe for c in cells} == {"tracking"}
    assert {c.config.task.sim.num_threads for c in cells} == {1}
    by_label: dict = {}
    for c in cells:
        for label in c.labels:
            by_label.setdefault(label, set()).add((c.seed, c.config.backend))
    for (experiment, variant), seeds in by_label.items():
        engines = len(EXPERIMENTS[experiment].train_backends)
        assert len(seeds) == 3 * engines, (experiment, variant)
    jump = [c for c in cells if ("obs_window", "ours") in c.labels]
    assert {(c.config.clips, c.config.iterations, c.config.checkpoint_every) for c in jump} == {
        ("findings:jump", 300, 30)
    }
    assert {j.clips for c in jump for j in c.evals if j.evaluation == "multi_jump"} == {
        "nightly:jump_000"
    }
    shared = [c for c in cells if ("diverse", "ours") in c.labels]
    assert len(shared) == 3
    for c in shared:
        assert {e for e, _ in c.labels} == {"action_prior", "friction_sweep", "ams", "diverse"}
        assert (c.config.clips, c.config.iterations) == ("findings", 300)
    sim = [c for c in cells if ("sim2sim", "ours") in c.labels]
    assert {(c.config.backend, c.config.clips, c.config.iterations) for c in sim} == {
        ("mujoco", "nightly", 100),
        ("pybullet", "nightly", 100),
    }


def test_findings_preset_on_the_paper_recipe_is_its_own_grid():
    from quadmimic.experiments.grid import RunRequest

    paper = expand("all", "findings", recipe="paper")
    assert {c.config.recipe for c in paper} == {"paper"}
    assert not {c.key for c in paper} & {c.key for c in expand("all", "findings")}
    request = RunRequest("all", "findings", recipe="paper")
    # A worker is always told the recipe: left to the default it would take the preset's.
    assert request.worker_args()[-4:-2] == ["--recipe", "paper"]
    assert RunRequest("all", "findings").recipe == "tracking"
