"""Training recipes: the paper's setup keeps its content hashes; the tracking recipe's keys."""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.agents.config import (
    config_hash,
    load_config_text,
    save_config,
    train_config,
)
from quadmimic.agents.evaluate import evaluation_task
from quadmimic.agents.recipes import LEVERS, RECIPES, TRACKING
from quadmimic.envs.config import ConfigError


def test_the_paper_recipe_keeps_the_hash_of_runs_made_before_recipes():
    assert config_hash(train_config()) == "45e3c1d171eb2dc7"
    assert config_hash(train_config({"recipe": "paper"})) == "45e3c1d171eb2dc7"
    assert train_config() == train_config({"recipe": "paper"})


def test_the_tracking_recipe_sets_its_keys_and_changes_the_hash():
    config = train_config({"recipe": "tracking"})
    assert config.recipe == "tracking"
    assert config.task.termination.com_error == TRACKING["task.termination.com_error"]
    assert config.task.observation_frame == "heading"
    assert config.task.start_sampling.mode == "adaptive"
    assert config.sampler.success == "tracked"
    assert config.task.reward.feet_weight == 0.6
    assert config_hash(config) != config_hash(train_config())
    assert load_config_text(save_config(config)) == config


def test_an_explicit_key_wins_over_the_recipe():
    config = train_config({"recipe": "tracking"}, {"task.observation_frame": "world"})
    assert config.task.observation_frame == "world"
    assert config.task.termination.com_error == 0.5


def test_every_lever_switches_a_key_of_the_recipe_back_to_the_paper():
    paper = train_config()
    for lever, keys in LEVERS.items():
        assert set(keys) <= set(TRACKING), lever
        ablated = train_config({"recipe": "tracking"}, dict(keys))
        for dotted in keys:
            section = ablated
            reference = paper
            for part in dotted.split("."):
                section, reference = getattr(section, part), getattr(reference, part)
            assert section == reference, (lever, dotted)


def test_unknown_recipe_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown recipe 'fast'"):
        train_config({"recipe": "fast"})
    assert set(RECIPES) == {"paper", "tracking", "randomized"}


def test_evaluation_ends_episodes_on_contact_only_whatever_the_recipe(motions):
    task = train_config({"recipe": "tracking"}).task
    evaluated = evaluation_task(task, motions, friction=None)
    assert not evaluated.termination.active
    assert evaluated.observation_frame == "heading"  # the policy's inputs stay as trained
    assert not evaluated.reference_state_init
    assert np.isclose(evaluated.episode_length_s, motions.duration.max() + 0.02)
