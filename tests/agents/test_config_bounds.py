"""Every number of a training config is finite and bounded, through ``-o key=value``.

The values are those of a hostile-input probe (memory errors, failures inside torch); each
must raise :class:`ConfigError` naming the dotted key and the bound.
"""

from __future__ import annotations

import pytest

from quadmimic.agents.config import config_hash, train_config
from quadmimic.envs.config import ConfigError, keys


@pytest.mark.parametrize(
    ("key", "value", "bound"),
    [
        ("num_envs", "1e8", "[1, 16384]"),
        ("ppo.net_arch", "1e6,1e6", "[1, 4096]"),
        ("ppo.net_arch", "64,0", "[1, 4096]"),
        ("ppo.ent_coef", "inf", "finite"),
        ("ppo.ent_coef", "2", "[0, 1]"),
        ("ppo.log_std_init", "700", "[-10, 2]"),
        ("ppo.learning_rate", "1e9", "(0, 1]"),
        ("ppo.target_kl", "nan", "finite"),
        ("ppo.n_steps", "1e7", "[2, 4096]"),
        ("ppo.n_epochs", "1e9", "[1, 100]"),
        ("eval.max_envs", "1e9", "[1, 16384]"),
        ("eval.com_threshold", "inf", "finite"),
        ("iterations", "1e300", "[1, 1e+07]"),
        ("seed", "-1", "[0, 4.29497e+09]"),
        ("task.reward.com_weight", "1e308", "[0, 1000]"),
        ("sampler.min_weight", "inf", "finite"),
    ],
)
def test_out_of_bound_values_name_the_key_and_the_bound(key, value, bound):
    with pytest.raises(ConfigError) as info:
        train_config({}, {key: value})
    message = str(info.value)
    assert key.split(".")[-1] in message
    assert bound in message


def test_samples_per_iteration_are_bounded():
    with pytest.raises(ConfigError, match=r"ppo\.n_steps × num_envs \(67108864\) must be <="):
        train_config({}, {"num_envs": 16384, "ppo.n_steps": 4096})


def test_too_many_layers_are_refused():
    with pytest.raises(ConfigError, match="1 to 16 layers"):
        train_config({}, {"ppo.net_arch": ",".join(["8"] * 17)})


def test_a_json_integer_beyond_a_float_is_a_config_error():
    with pytest.raises(ConfigError, match="num_envs"):
        train_config({"num_envs": 10**400}, {})


def test_every_float_key_refuses_nan():
    config = train_config({}, {})
    checked = 0
    for key in keys(config):
        value = config
        for part in key.split("."):
            value = getattr(value, part)
        if not isinstance(value, float):
            continue
        with pytest.raises(ConfigError, match="finite") as info:
            train_config({}, {key: "nan"})
        assert key.split(".")[-1] in str(info.value), key
        checked += 1
    assert checked >= 25


def test_valid_configs_keep_their_hash():
    # Bounds are field metadata the hash ignores: the paper's run keeps its address.
    assert config_hash(train_config()) == "45e3c1d171eb2dc7"
    assert config_hash(train_config({}, {"num_envs": 16384})) != "45e3c1d171eb2dc7"
