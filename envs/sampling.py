"""Clip samplers: which clip an episode imitates. F4 adds AMS and prioritized sampling.

A sampler is any object with ``sample(num, rng) -> clip ids``; the env calls it on every reset
it does not get explicit clip ids for. A sampler that also has
``record_episodes(clip_ids, failed)`` is told, after every step, which episodes ended there and
whether they ended by early termination (failure-weighted samplers learn from this).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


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
