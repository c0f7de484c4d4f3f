"""Randomised training and disturbed evaluation: the draws reach the metrics, a resumed
randomised run is the uninterrupted one, and an evaluation's pushes depend on its seed only."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from quadmimic.agents.config import config_hash, train_config
from quadmimic.agents.evaluate import ClipEvaluator, disturbances, evaluation_task
from quadmimic.agents.recipes import RECIPES
from quadmimic.agents.trainer import train
from quadmimic.envs.config import ConfigError, TaskConfig, override
from quadmimic.envs.motion_library import MotionLibrary
from tests.agents.checkpoint_helpers import TINY, assert_same_tables, copy_run
from tests.conftest import BACKENDS

RANDOMIZED_TINY = {
    "task.randomization.friction_range": (0.5, 1.0),
    "task.randomization.added_mass_range": (-0.5, 0.5),
    "task.randomization.latency_ms_range": (0.0, 20.0),
    "task.randomization.observation_noise": 0.01,
    "task.randomization.push_velocity_range": (0.2, 0.4),
    "task.randomization.push_interval_s": 0.04,
    "task.episode_length_s": 0.1,  # 5 steps: episodes end within each 8-step rollout
}


def test_the_randomized_recipe_is_the_paper_plus_randomisation():
    config = train_config({"recipe": "randomized"})
    assert config.task.randomization.enabled
    assert config_hash(config) != config_hash(train_config())
    paper = train_config()
    assert config.task.reward == paper.task.reward and config.sampler == paper.sampler
    assert set(RECIPES["randomized"]) <= {k for k in RECIPES["randomized"] if "randomization" in k}


@pytest.fixture(scope="module")
def randomized_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("randomized") / "run"
    train(train_config(TINY, RANDOMIZED_TINY), run, progress=False)
    return run


def test_each_iterations_draws_are_logged(randomized_run):
    metrics = pd.read_csv(randomized_run / "metrics.csv")
    friction = metrics["randomization/friction"].dropna()
    assert len(friction) >= 1 and friction.between(0.5, 1.0).all()
    assert metrics["randomization/latency_ms"].dropna().between(0.0, 20.0).all()
    assert (metrics["randomization/pushes"].dropna() >= 1).all()  # a push every 1–3 steps
    assert "randomization/kp_scale" not in metrics  # off: no column


def test_a_resumed_randomized_run_is_the_uninterrupted_run(randomized_run, tmp_path):
    run = copy_run(randomized_run, tmp_path / "resumed", keep_up_to=2)
    train(train_config(TINY, RANDOMIZED_TINY), run, resume=True, progress=False)
    assert_same_tables(randomized_run, run)


def test_evaluation_is_at_the_nominal_robot_plus_the_disturbances_asked():
    motions = MotionLibrary.from_clip_set("smoke:trot")
    trained = override(TaskConfig(), {"randomization.friction_range": (0.4, 1.2)})
    assert not evaluation_task(trained, motions, None).randomization.enabled
    task = evaluation_task(trained, motions, 0.3, disturbances(push=0.5, latency_ms=20.0))
    r = task.randomization
    assert r.push_velocity_range == (0.5, 0.5) and r.latency_ms_range == (20.0, 20.0)
    assert r.friction_range is None and task.sim.friction == 0.3
    assert not disturbances().enabled
    with pytest.raises(ConfigError, match=">= 0"):
        disturbances(push=-1.0)


def _still(obs: np.ndarray) -> np.ndarray:
    return np.zeros((len(obs), 12))


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_pushed_evaluation_repeats_and_differs_from_an_unpushed_one(backend):
    motions = MotionLibrary.from_clip_set("smoke:trot")
    task = override(TaskConfig(), {"sim.num_threads": 1})
    pushed = ClipEvaluator(motions, task, backend=backend, randomization=disturbances(1.0))
    first = pushed.run(_still).per_clip
    again = pushed.run(_still).per_clip  # the same env (MuJoCo) or a new world (PyBullet)
    pd.testing.assert_frame_equal(first, again, check_exact=True)
    plain = ClipEvaluator(motions, task, backend=backend)
    calm = plain.run(_still).per_clip
    assert first["com_error_mean"].iloc[0] != calm["com_error_mean"].iloc[0]
    pushed.close()
    plain.close()
