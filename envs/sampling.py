"""Clip samplers: which clip an episode imitates. F4 adds AMS and prioritized sampling.

A sampler is any object with ``sample(num, rng) -> clip ids``; the env calls it on every reset
it does not get explicit clip ids for. A sampler that also has
``record_episodes(clip_ids, failed)`` is told, after every step, which episodes ended there and
whether they ended by early termination (failure-weighted samplers learn from this).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from quadmimic.envs.config import StartSamplingConfig


class ClipSampler(Protocol):
    def sample(self, num: int, rng: np.random.Generator) -> np.ndarray:
        """``num`` clip ids."""


class UniformSampler:
    """Every clip equally likely (the paper's baseline)."""

    def __init__(self, num_clips: int):
        if num_clips < 1:
            raise ValueError("UniformSampler needs at least one clip")
        self.num_clips = num_clips

    def sample(self, num: int, rng: np.random.Generator) -> np.ndarray:
        return rng.integers(0, self.num_clips, size=num)


class StartTimeSampler:
    """Where in its clip each episode starts: uniform (the paper) or failure-binned.

    ``adaptive`` (BeyondMimic / mjlab's tracking task): each clip is cut into bins of
    ``config.bin_s``; every episode that ends adds an attempt to the bin it started in and, if
    it ended by early termination, a failure to the bin it failed in. A start bin is drawn
    with probability ``(1 - uniform_share) · failure rate + uniform_share / bins`` within its
    clip, and the start time uniformly inside the bin. Counts decay per recorded episode.
    """

    def __init__(self, config: StartSamplingConfig, durations: np.ndarray, control_dt: float):
        self.config = config
        # Leave at least one control step of reference after the start.
        self.spans = np.maximum(np.asarray(durations, dtype=float) - control_dt, 0.0)
        self.num_bins = np.maximum(np.ceil(self.spans / config.bin_s).astype(np.int64), 1)
        self.bin_start = np.concatenate([[0], np.cumsum(self.num_bins)[:-1]])
        total = int(self.num_bins.sum())
        self.failures = np.zeros(total)
        self.attempts = np.zeros(total)

    @property
    def adaptive(self) -> bool:
        return self.config.mode == "adaptive"

    def sample(self, clip_ids: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        spans = self.spans[clip_ids]
        if not self.adaptive:
            return rng.uniform(0.0, 1.0, len(clip_ids)) * spans
        u_bin, u_within = rng.uniform(0.0, 1.0, (2, len(clip_ids)))
        out = np.empty(len(clip_ids))
        for i, clip in enumerate(clip_ids):
            probs = self.bin_probabilities(int(clip))
            b = min(int(np.searchsorted(np.cumsum(probs), u_bin[i], side="right")), len(probs) - 1)
            width = spans[i] / len(probs)
            out[i] = (b + u_within[i]) * width
        return out

    def bin_probabilities(self, clip: int) -> np.ndarray:
        bins = slice(self.bin_start[clip], self.bin_start[clip] + self.num_bins[clip])
        rate = self.failures[bins] / np.maximum(self.attempts[bins], 1.0)
        share = self.config.uniform_share
        if rate.sum() <= 0.0:
            return np.full(len(rate), 1.0 / len(rate))
        return (1.0 - share) * rate / rate.sum() + share / len(rate)

    def record(
        self,
        clip_ids: np.ndarray,
        start_times: np.ndarray,
        end_times: np.ndarray,
        failed: np.ndarray,
    ) -> None:
        """Episodes that ended: their clip, start and end time, and whether they failed."""
        if not self.adaptive or len(clip_ids) == 0:
            return
        decay = self.config.decay ** len(clip_ids)
        self.failures *= decay
        self.attempts *= decay
        np.add.at(self.attempts, self._bin(clip_ids, start_times), 1.0)
        if failed.any():
            np.add.at(self.failures, self._bin(clip_ids[failed], end_times[failed]), 1.0)

    def _bin(self, clip_ids: np.ndarray, times: np.ndarray) -> np.ndarray:
        spans = np.maximum(self.spans[clip_ids], 1e-9)
        frac = np.clip(times / spans, 0.0, 1.0 - 1e-9)
        return self.bin_start[clip_ids] + (frac * self.num_bins[clip_ids]).astype(np.int64)

    def state_dict(self) -> dict[str, list[float]]:
        return {"failures": self.failures.tolist(), "attempts": self.attempts.tolist()}

    def load_state_dict(self, state: dict[str, list[float]]) -> None:
        failures = np.asarray(state["failures"], dtype=float)
        attempts = np.asarray(state["attempts"], dtype=float)
        if failures.shape != self.failures.shape or attempts.shape != self.attempts.shape:
            raise ValueError("start-time sampler state does not match this clip set")
        self.failures, self.attempts = failures, attempts
