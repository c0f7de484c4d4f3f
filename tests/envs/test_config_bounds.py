"""Every number of the task config is finite and inside a stated physical bound.

The values are those of a hostile-input probe: each hung, overflowed or failed deep inside
torch before; each must now raise :class:`ConfigError` naming the dotted key and its bound.
"""

from __future__ import annotations

import typing

import pytest

from quadmimic.envs.config import ConfigError, TaskConfig, keys, override


@pytest.mark.parametrize(
    ("key", "value", "bound"),
    [
        ("action_filter_window", "1000000", "[1, 50]"),
        ("action_filter_window", "0", "[1, 50]"),
        ("episode_length_s", "inf", "finite"),
        ("episode_length_s", "1e9", "(0, 3600]"),
        ("reward.com_weight", "1e308", "[0, 1000]"),
        ("reward.feet_sensitivity", "-1", "[0, 10000]"),
        ("sim.timestep", "1e-300", "[0.0001, 0.01]"),
        ("sim.control_dt", "1e300", "[0.001, 0.1]"),
        ("sim.kp", "1e30", "(0, 10000]"),
        ("sim.num_threads", "1e6", "[1, 256]"),
        ("sim.contact_timeconst", "1e10", "[0, 1]"),
        ("reference_offsets", "-1e300,1", "[-10, 10]"),
        ("termination.com_error", "1e300", "(0, 100]"),
        ("termination.orientation_error", "7", "(0, 3.14159]"),
        ("start_sampling.decay", "nan", "finite"),
    ],
)
def test_out_of_bound_values_name_the_key_and_the_bound(key, value, bound):
    with pytest.raises(ConfigError) as info:
        override(TaskConfig(), {key: value})
    message = str(info.value)
    assert key.split(".")[-1] in message
    assert bound in message


def _float_keys() -> list[str]:
    out = []
    for key in keys(TaskConfig()):
        *sections, leaf = key.split(".")
        cls = TaskConfig
        for section in sections:
            cls = typing.get_type_hints(cls)[section]
        hint = typing.get_type_hints(cls)[leaf]
        if hint is float or float in typing.get_args(hint):
            out.append(key)
    return out


@pytest.mark.parametrize("text", ["nan", "inf", "-inf", "1e400"])
def test_every_float_key_refuses_non_finite_values(text):
    float_keys = _float_keys()
    assert len(float_keys) >= 15  # reward, sim, termination, start sampling, the task's own
    for key in float_keys:
        with pytest.raises(ConfigError, match="finite") as info:
            override(TaskConfig(), {key: text})
        assert key.split(".")[-1] in str(info.value), key


def test_an_episode_shorter_than_one_control_step_is_refused():
    with pytest.raises(ConfigError, match="at least one control step"):
        override(TaskConfig(), {"episode_length_s": 0.001})


def test_defaults_and_the_paper_values_still_pass():
    config = override(TaskConfig(), {"action_filter_window": 50, "episode_length_s": 3600})
    assert config.max_episode_steps == 180_000


@pytest.mark.parametrize("num_envs", [0, 10**8, 1.5, float("nan")])
def test_every_batch_bounds_num_envs(num_envs):
    # `bench perf env --num-envs` and evaluation build batches without a TrainConfig.
    from quadmimic.envs.registry import make

    with pytest.raises(ConfigError, match=r"num_envs must be"):
        make("a1_imitation", None, num_envs=num_envs)
