"""The decision rule on synthetic numbers: both directions, inconclusive, degenerate inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadmimic.envs.config import ConfigError
from quadmimic.experiments.catalog import EXPERIMENTS
from quadmimic.experiments.spec import Experiment, Variant
from quadmimic.experiments.stats import T95, mean_ci
from quadmimic.experiments.verdict import (
    CONTRADICTED,
    INCONCLUSIVE,
    REPRODUCED,
    Finding,
    decide,
    decide_finding,
    interval,
    t95,
)

LOWER = Finding("f", "claim", "failed_clips", "ams", "uniform", direction="less")
HIGHER = Finding("g", "claim", "train_tracked", "ours", "prior")
LEVEL = Finding("h", "claim", "validation_survived", "ours", threshold=0.85)


def test_t_quantile_matches_the_table_and_tends_to_the_normal():
    for df, expected in enumerate(T95, start=1):
        assert t95(df) == pytest.approx(expected, abs=6e-4)
    assert t95(1e7) == pytest.approx(1.95996, abs=1e-4)
    assert T95[1] < t95(1.5) < T95[0]  # fractional Welch df lie between their neighbours
    with pytest.raises(ConfigError):
        t95(0)


def test_welch_interval_by_hand():
    a, b = [3.0, 5.0, 4.0], [9.0, 7.0, 11.0, 9.0]
    va, vb = np.var(a, ddof=1) / 3, np.var(b, ddof=1) / 4
    df = (va + vb) ** 2 / (va**2 / 2 + vb**2 / 3)
    mean, low, high, seeds = interval(a, b)
    assert mean == pytest.approx(-5.0)
    assert (high - low) / 2 == pytest.approx(t95(df) * math.sqrt(va + vb))
    assert seeds == (3, 4)


def test_one_sample_interval_is_the_reports_mean_ci():
    values = [0.8, 0.9, 0.95]
    mean, low, high, _ = interval(values)
    assert (mean, (high - low) / 2) == pytest.approx(mean_ci(values), rel=1e-3)  # T95: 3 digits


def test_reproduced_when_the_interval_is_on_the_papers_side():
    effect = decide_finding(LOWER, [1, 2, 1], [8, 9, 7])  # AMS fails on fewer clips
    assert effect.verdict == REPRODUCED and effect.high < 0
    assert decide_finding(HIGHER, [0.9, 0.8, 0.85], [0.3, 0.4, 0.2]).verdict == REPRODUCED


def test_contradicted_when_the_interval_is_on_the_other_side():
    assert decide_finding(LOWER, [8, 9, 7], [1, 2, 1]).verdict == CONTRADICTED
    assert decide_finding(HIGHER, [0.3, 0.4, 0.2], [0.9, 0.8, 0.85]).verdict == CONTRADICTED
    assert decide_finding(LEVEL, [0.5, 0.55, 0.6]).verdict == CONTRADICTED


def test_inconclusive_when_the_interval_straddles():
    effect = decide_finding(LOWER, [1, 9, 4], [2, 8, 6])
    assert effect.verdict == INCONCLUSIVE and effect.low < 0 < effect.high
    assert decide_finding(LEVEL, [0.7, 0.95, 1.0]).verdict == INCONCLUSIVE


def test_a_level_threshold_moves_the_decision():
    values = [0.9, 0.92, 0.91]
    assert decide_finding(LEVEL, values).verdict == REPRODUCED
    high_bar = Finding("h", "claim", "validation_survived", "ours", threshold=0.95)
    assert decide_finding(high_bar, values).verdict == CONTRADICTED


def test_fewer_than_two_seeds_is_inconclusive_without_an_interval():
    for values, baseline in (([1.0], [5.0, 6.0]), ([1.0, 2.0], [5.0]), ([], [])):
        effect = decide_finding(LOWER, values, baseline)
        assert effect.verdict == INCONCLUSIVE and "fewer than 2 seeds" in effect.reason
        assert math.isnan(effect.mean)
    assert decide_finding(LEVEL, [0.99]).verdict == INCONCLUSIVE
    # Missing numbers (a run without that evaluation) are not seeds.
    assert decide_finding(LOWER, [1.0, None, math.nan], [5.0, 6.0]).verdict == INCONCLUSIVE


def test_zero_variance_decides_by_the_point_and_says_so():
    effect = decide_finding(LOWER, [0, 0, 0], [3, 3, 3])
    assert effect.verdict == REPRODUCED and effect.low == effect.high == -3
    assert effect.reason == "zero variance across seeds"
    tie = decide_finding(LOWER, [2, 2, 2], [2, 2, 2])
    assert tie.verdict == INCONCLUSIVE and tie.mean == 0
    # One side without spread: Welch's interval comes from the other side alone.
    one_sided = decide_finding(LOWER, [0, 0, 0], [2, 4, 3])
    assert one_sided.low < one_sided.high
    assert one_sided.high - one_sided.low == pytest.approx(2 * t95(2) * 1 / math.sqrt(3))


def test_decide_is_strict_at_the_threshold():
    assert decide(0.0, 1.0, "greater") == INCONCLUSIVE
    assert decide(1e-9, 1.0, "greater") == REPRODUCED
    assert decide(-1.0, -1e-9, "less") == REPRODUCED
    assert decide(0.1, 0.3, "greater", threshold=0.2) == INCONCLUSIVE
    with pytest.raises(ConfigError):
        decide(0.0, 1.0, "sideways")


def test_bad_findings_are_config_errors():
    with pytest.raises(ConfigError, match="unknown metric"):
        Finding("x", "c", "speed", "ours")
    with pytest.raises(ConfigError, match="direction"):
        Finding("x", "c", "failed_clips", "ours", "uniform", direction="down")
    with pytest.raises(ConfigError, match="its baseline"):
        Finding("x", "c", "failed_clips", "ours", "ours")
    with pytest.raises(ConfigError, match="unknown variants"):
        Experiment("e", "t", "c", (Variant("ours", "o"),), findings=(LOWER,))


def test_every_experiment_declares_findings_on_its_own_variants():
    for experiment in EXPERIMENTS.values():
        # robustness decides no finding yet: its grid is read off the heat maps.
        assert experiment.findings or experiment.name == "robustness", experiment.name
        names = {v.name for v in experiment.variants}
        for finding in experiment.findings:
            assert finding.variant in names and finding.baseline in names | {None}
