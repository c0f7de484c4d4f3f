from __future__ import annotations

import dataclasses

import pytest

from quadmimic.envs.config import (
    PAPER_REFERENCE_OFFSETS,
    ConfigError,
    TaskConfig,
    from_dict,
    override,
    parse_overrides,
    to_dict,
)


def test_defaults_are_the_papers_numbers():
    cfg = TaskConfig()
    assert cfg.reference_offsets == (-1.0, -0.5, -0.2, -0.02, 0.02, 0.2, 0.5, 1.0)
    r = cfg.reward
    assert (r.com_weight, r.orientation_weight, r.feet_weight) == (0.7, 0.5, 0.15)
    assert (r.com_sensitivity, r.orientation_sensitivity, r.feet_sensitivity) == (12.5, 20.0, 40.0)
    assert r.maximum == pytest.approx(1.35)
    assert (cfg.sim.kp, cfg.sim.kd, cfg.sim.friction, cfg.sim.control_dt) == (50.0, 2.0, 0.8, 0.02)
    assert cfg.max_episode_steps == 500
    assert cfg.action_mode == "nominal" and cfg.action_filter_window == 2


def test_config_is_frozen():
    cfg = TaskConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.sim.friction = 0.3  # type: ignore[misc]


def test_dotted_overrides_from_cli_strings():
    cfg = override(
        TaskConfig(),
        parse_overrides(
            [
                "sim.friction=0.3",
                "reward.com_weight=1",
                "action_mode=reference",
                "reference_offsets=0.0",
                "early_termination=false",
            ]
        ),
    )
    assert cfg.sim.friction == 0.3 and cfg.reward.com_weight == 1.0
    assert cfg.action_mode == "reference" and cfg.reference_offsets == (0.0,)
    assert cfg.early_termination is False
    assert TaskConfig().sim.friction == 0.8  # the default is untouched


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("sim.fricton", "0.3", "did you mean sim.friction"),
        ("reward.w1", "0.3", "unknown config key 'reward.w1'"),
        ("sim.friction", "-1", "sim.friction must be in (0, 10]"),
        ("sim.friction", "abc", "sim.friction: cannot read 'abc'"),
        ("action_mode", "prior", "action_mode must be one of"),
        ("reference_offsets", "0.5,0.1", "reference_offsets must be increasing"),
        ("sim.timestep", "0.003", "must be a multiple of sim.timestep"),
        ("sim.timestep", "0.004", "contact_timeconst"),
        ("sim", "1", "sim is a section"),
        ("early_termination", "maybe", "must be a boolean"),
        ("reward.feet_weight", "nan", "reward.feet_weight must be finite"),
        ("sim.num_threads", "1.5", "must be an integer"),
        ("sim.control_dt", "inf", "sim.control_dt must be finite"),
    ],
)
def test_wrong_key_or_value_is_a_clear_error(key, value, message):
    with pytest.raises(
        ConfigError,
        match=message.replace("(", r"\(")
        .replace(")", r"\)")
        .replace("[", r"\[")
        .replace("]", r"\]"),
    ):
        override(TaskConfig(), {key: value})


def test_round_trip_through_a_dict():
    cfg = override(TaskConfig(), {"sim.friction": 1.5, "reference_offsets": (0.0,)})
    assert from_dict(TaskConfig, to_dict(cfg)) == cfg
    with pytest.raises(ConfigError, match=r"unknown config key 'sim\.nope'"):
        from_dict(TaskConfig, {"sim": {"nope": 1}})


def test_malformed_override_syntax():
    with pytest.raises(ConfigError, match="key=value"):
        parse_overrides(["sim.friction"])


def test_paper_offsets_exclude_the_current_frame():
    assert 0.0 not in PAPER_REFERENCE_OFFSETS
