"""Fuzzing the ``-o key=value`` grammar: any overrides give a valid config or ConfigError.

Random keys (real dotted keys, near misses, sections, junk) and values (numbers, NaN, inf,
huge, negative, lists, booleans, words, empty) go through :func:`parse_overrides` and
:func:`train_config`, as ``bench train -o`` does, and random nested dicts through
:func:`train_config` as a ``--config`` file. Derandomized, so CI sees the same cases.
"""

from __future__ import annotations

import math

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from quadmimic.agents.config import TrainConfig, config_hash, train_config
from quadmimic.envs.config import ConfigError, keys, parse_overrides

FUZZ = settings(
    max_examples=200,
    deadline=2000,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
KEYS = keys(TrainConfig())
_KEY = st.one_of(
    st.sampled_from(KEYS),
    st.sampled_from(KEYS),
    st.sampled_from(KEYS),
    st.sampled_from(KEYS).map(lambda k: k + "x"),
    st.sampled_from(["task", "ppo", "task.reward", "", ".", "ppo..n_steps", "recipe", "env"]),
    st.text(max_size=10),
)
_VALUE = st.one_of(
    st.sampled_from(
        [
            *("nan", "inf", "-inf", "1e400", "1e308", "-1", "0", "1", "2", "0.5", "1e8", "-0"),
            *("true", "false", "none", "None", "", "1,2", "(3, 4)", "[]", "256,256", "1e6,1e6"),
            *("ams", "uniform", "tracked", "heading", "adaptive", "paper", "tracking", "trot"),
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(0.0, 1.0).map(repr),
    st.integers(1, 64).map(str),
    st.integers(-(10**30), 10**30).map(str),
    st.text(max_size=6),
)


def _check(config: TrainConfig) -> None:
    event("valid config")
    assert isinstance(config, TrainConfig)
    config_hash(config)  # hashable: plain JSON throughout
    for key in keys(config):
        value = config
        for part in key.split("."):
            value = getattr(value, part)
        for item in value if isinstance(value, tuple) else (value,):
            if isinstance(item, float):
                assert math.isfinite(item), key
    assert config.num_envs <= 16384 and max(config.ppo.net_arch) <= 4096


@FUZZ
@given(st.lists(st.tuples(_KEY, st.sampled_from(["=", "=", "=", "", "=="]), _VALUE), max_size=3))
def test_overrides_give_a_valid_config_or_a_config_error(items):
    texts = [f"{key}{sep}{value}" for key, sep, value in items]
    try:
        config = train_config({}, parse_overrides(texts))
    except ConfigError:
        return
    _check(config)


_JSON = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(10**400), 10**400),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=5),
    ),
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=8,
)


@FUZZ
@given(st.dictionaries(_KEY, _JSON, max_size=4))
def test_config_files_give_a_valid_config_or_a_config_error(data):
    try:
        config = train_config(data, {})
    except ConfigError:
        return
    _check(config)
