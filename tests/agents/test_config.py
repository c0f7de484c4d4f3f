from __future__ import annotations

import pytest

from quadmimic.agents.config import (
    TrainConfig,
    config_hash,
    load_config_text,
    save_config,
    train_config,
)
from quadmimic.envs.config import ConfigError


def test_env_default_task_applies_and_overrides_go_on_top():
    config = train_config({"env": "a1_imitation_current_frame"}, {"task.sim.friction": "0.3"})
    assert config.task.reference_offsets == (0.0,)
    assert config.task.sim.friction == 0.3
    assert train_config({"env": "a1_imitation_action_prior"}).task.action_mode == "reference"


def test_paper_settings_are_the_defaults():
    config = TrainConfig()
    assert config.ppo.net_arch == (256, 256)
    assert config.ppo.activation == "leaky_relu"
    assert config.ppo.ent_coef == 1e-4
    assert config.num_envs == 100
    assert config.eval.interval == 200
    assert config.sampler.unsuccessful_share == 0.7


def test_cross_field_check_sees_final_values_whatever_the_order():
    config = train_config(overrides={"num_envs": 8, "ppo.n_steps": 16, "ppo.batch_size": 64})
    assert config.steps_per_iteration == 128
    with pytest.raises(ConfigError, match="batch_size"):
        train_config(overrides={"num_envs": 8, "ppo.n_steps": 16})


def test_wrong_keys_and_values_name_the_key():
    with pytest.raises(ConfigError, match=r"did you mean ppo\.n_steps"):
        train_config(overrides={"ppo.n_step": 3})
    with pytest.raises(ConfigError, match=r"sampler\.name"):
        train_config(overrides={"sampler.name": "greedy"})
    with pytest.raises(ConfigError, match="env must be one of"):
        train_config({"env": "a1_walk"})


def test_json_round_trip_and_content_hash():
    config = train_config(overrides={"seed": 3, "ppo.learning_rate": 1e-4})
    assert load_config_text(save_config(config)) == config
    assert config_hash(config) == config_hash(load_config_text(save_config(config)))
    assert config_hash(config) != config_hash(train_config(overrides={"seed": 4}))
    with pytest.raises(ConfigError, match="JSON"):
        load_config_text("{not json")
