from __future__ import annotations

import numpy as np
import pytest

from quadmimic.envs.sampling import (
    AdaptiveMotionSampler,
    PrioritizedClipSampler,
    SamplerConfig,
    UniformClipSampler,
    make_sampler,
)


def fake_evaluation(num_clips: int, successful: list[int]) -> np.ndarray:
    """What an evaluator reports: which clips were tracked to the end."""
    survived = np.zeros(num_clips, bool)
    survived[successful] = True
    return survived


def test_all_clips_start_unsuccessful_and_every_draw_comes_from_u():
    sampler = AdaptiveMotionSampler(10)
    assert sampler.stats() == {"ams/unsuccessful": 10, "ams/successful": 0}
    draws = sampler.sample(10, np.random.default_rng(0))
    assert sorted(draws.tolist()) == list(range(10))  # one pass over the deck: no re-draws


def test_split_is_seventy_thirty_over_many_draws():
    sampler = AdaptiveMotionSampler(20, SamplerConfig(unsuccessful_share=0.7))
    sampler.update_from_evaluation(fake_evaluation(20, list(range(5))), iteration=200)
    draws = sampler.sample(20_000, np.random.default_rng(1))
    share_u = np.mean(draws >= 5)
    # Binomial standard error at n = 20,000 is 0.0032; 0.015 is ~5 sigma.
    assert share_u == pytest.approx(0.7, abs=0.015)


def test_no_clip_is_redrawn_before_its_set_is_used_up():
    sampler = AdaptiveMotionSampler(12)
    successful = [0, 3, 7]
    sampler.update_from_evaluation(fake_evaluation(12, successful), iteration=200)
    rng = np.random.default_rng(2)
    seen = {"s": [], "u": []}
    for _ in range(300):
        (clip,) = sampler.sample(1, rng)
        seen["s" if clip in successful else "u"].append(int(clip))
    for key, members in (("s", successful), ("u", [c for c in range(12) if c not in successful])):
        sequence = seen[key]
        for start in range(0, len(sequence) - len(members) + 1, len(members)):
            block = sequence[start : start + len(members)]
            assert sorted(block) == sorted(members), f"{key}: re-drawn inside a pass: {block}"


def test_reclassification_moves_clips_both_ways():
    sampler = AdaptiveMotionSampler(6)
    sampler.update_from_evaluation(fake_evaluation(6, [0, 1, 2]), iteration=200)
    assert sampler.members("successful").tolist() == [0, 1, 2]
    sampler.update_from_evaluation(fake_evaluation(6, [2, 4]), iteration=400)
    assert sampler.members("successful").tolist() == [2, 4]
    assert sampler.members("unsuccessful").tolist() == [0, 1, 3, 5]
    assert [e["iteration"] for e in sampler.evaluations] == [200, 400]


def test_empty_unsuccessful_or_successful_set_draws_from_the_other():
    rng = np.random.default_rng(3)
    sampler = AdaptiveMotionSampler(4)
    sampler.update_from_evaluation(fake_evaluation(4, [0, 1, 2, 3]), iteration=200)
    assert sorted(sampler.sample(8, rng).tolist()) == [0, 0, 1, 1, 2, 2, 3, 3]
    sampler.update_from_evaluation(fake_evaluation(4, []), iteration=400)
    assert sorted(sampler.sample(4, rng).tolist()) == [0, 1, 2, 3]


def test_ams_state_round_trip_continues_the_same_draws():
    sampler = AdaptiveMotionSampler(9)
    sampler.update_from_evaluation(fake_evaluation(9, [1, 5]), iteration=200)
    rng = np.random.default_rng(4)
    sampler.sample(5, rng)
    state, rng_state = sampler.state_dict(), rng.bit_generator.state
    expected = sampler.sample(30, rng)
    restored = AdaptiveMotionSampler(9)
    restored.load_state_dict(state)
    rng2 = np.random.default_rng()
    rng2.bit_generator.state = rng_state
    np.testing.assert_array_equal(restored.sample(30, rng2), expected)


def test_state_of_another_sampler_is_refused():
    with pytest.raises(ValueError, match="ams"):
        UniformClipSampler(3).load_state_dict(AdaptiveMotionSampler(3).state_dict())


def test_prioritized_prefers_failing_clips_and_keeps_solved_ones():
    sampler = PrioritizedClipSampler(3, SamplerConfig(failure_decay=0.5, min_weight=0.05))
    for _ in range(20):
        sampler.record_episodes(np.array([0, 1, 2]), np.array([True, False, False]))
    weights = sampler.weights()
    assert weights[0] > 0.9
    assert weights[1] > 0.0 and weights[1] == pytest.approx(weights[2])
    draws = sampler.sample(10_000, np.random.default_rng(5))
    assert np.mean(draws == 0) == pytest.approx(weights[0], abs=0.02)


def test_samplers_by_name():
    for name, cls in (
        ("uniform", UniformClipSampler),
        ("ams", AdaptiveMotionSampler),
        ("prioritized", PrioritizedClipSampler),
    ):
        assert isinstance(make_sampler(SamplerConfig(name=name), 5), cls)


def test_weights_change_nothing_when_absent_or_all_one():
    for name in ("uniform", "ams", "prioritized"):
        plain = make_sampler(SamplerConfig(name=name), 4)
        ones = make_sampler(SamplerConfig(name=name), 4, np.ones(4, dtype=int))
        assert ones.clip_weights is None
        draws = [s.sample(50, np.random.default_rng(3)) for s in (plain, ones)]
        np.testing.assert_array_equal(draws[0], draws[1])
        assert "clip_weights" not in plain.state_dict()


@pytest.mark.parametrize("name", ["uniform", "prioritized"])
def test_a_clip_of_weight_n_is_drawn_n_times_as_often(name):
    sampler = make_sampler(SamplerConfig(name=name), 3, np.array([4, 1, 1]))
    ids = sampler.sample(60_000, np.random.default_rng(0))
    share = np.bincount(ids, minlength=3) / len(ids)
    np.testing.assert_allclose(share, [4 / 6, 1 / 6, 1 / 6], atol=0.01)


def test_ams_deals_a_clip_of_weight_n_as_n_cards():
    sampler = make_sampler(SamplerConfig(name="ams"), 3, np.array([3, 1, 1]))
    ids = sampler.sample(5, np.random.default_rng(0))  # one full deck of U: 3 + 1 + 1 cards
    assert sorted(ids.tolist()) == [0, 0, 0, 1, 2]
    state = sampler.state_dict()
    assert state["clip_weights"] == [3, 1, 1]
    other = make_sampler(SamplerConfig(name="ams"), 3, np.array([2, 1, 1]))
    with pytest.raises(ValueError, match="clip weights"):
        other.load_state_dict(state)
    same = make_sampler(SamplerConfig(name="ams"), 3, np.array([3, 1, 1]))
    same.load_state_dict(state)
    np.testing.assert_array_equal(same.clip_weights, [3, 1, 1])


@pytest.mark.parametrize("bad", [[0, 1, 1], [1, 1], [1.5, 1, 1], [1, 1, 10_000]])
def test_bad_weights_are_refused(bad):
    with pytest.raises(ValueError, match="clip weights"):
        make_sampler(SamplerConfig(name="uniform"), 3, np.array(bad))
