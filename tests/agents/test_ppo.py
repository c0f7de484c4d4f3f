from __future__ import annotations

import pickle

import pytest

from quadmimic.agents.ppo import AdaptiveKLRate


def test_adaptive_rate_follows_the_kl_and_stays_in_bounds():
    rate = AdaptiveKLRate(3e-4, desired_kl=0.01)
    rate.update(0.05)  # > 2 × desired: slow down
    assert rate(1.0) == pytest.approx(2e-4)
    rate.update(0.012)  # within [desired / 2, 2 × desired]: keep
    assert rate(0.5) == pytest.approx(2e-4)
    rate.update(0.001)  # < desired / 2: speed up
    assert rate(0.0) == pytest.approx(3e-4)
    for _ in range(100):
        rate.update(10.0)
    assert rate.rate == AdaptiveKLRate.MIN_RATE
    for _ in range(100):
        rate.update(0.0)
    assert rate.rate == AdaptiveKLRate.MAX_RATE


def test_the_rate_survives_pickling_as_sb3_saves_it():
    rate = AdaptiveKLRate(3e-4, desired_kl=0.01)
    rate.update(1.0)
    assert pickle.loads(pickle.dumps(rate)).rate == rate.rate
