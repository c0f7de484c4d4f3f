"""Which clip an episode imitates and where in it the episode starts, with their configs.

Clip samplers, chosen by name (:class:`SamplerConfig`): ``uniform``, ``ams`` (the paper's
Adaptive Motion Sampling) and ``prioritized`` (failure-weighted, as PHC / ProtoMotions do).
Every one has ``sample(num, rng)`` (the env's reset hook, :class:`ClipSampler`),
``record_episodes(clip_ids, failed)`` (told after every step which episodes ended and
whether by early termination), ``update_from_evaluation(successful, iteration)`` (told the
result of a full-set evaluation), ``stats()`` (numbers for the metrics table) and
``state_dict`` / ``load_state_dict`` (saved in checkpoints as plain JSON, so a resumed run
draws exactly what it would have drawn).

:class:`StartTimeSampler` draws the start time inside the chosen clip
(:class:`StartSamplingConfig`): uniform, as the paper, or failure-binned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from quadmimic.assets.validation import NEW_SWITCH, check_fields, require


@dataclass(frozen=True)
class SamplerConfig:
    """Which clip each episode imitates (the clip samplers below, by ``name``)."""

    name: Literal["uniform", "ams", "prioritized"] = "ams"
    """``ams``: the paper's method; ``uniform``: its baseline; ``prioritized``: the
    failure-weighted sampling of PHC / ProtoMotions, for comparison."""
    unsuccessful_share: float = 0.7
    """AMS: share of episodes drawn from the unsuccessful set (the paper's 70 / 30 split)."""
    failure_decay: float = 0.9
    """Prioritized: EMA decay of a clip's failure rate per episode; 0.9 remembers about the
    last ten episodes of a clip, so a clip that is solved drops out within a few resets."""
    min_weight: float = 0.05
    """Prioritized: weight floor added to every clip's failure rate, so solved clips stay in
    the mix and are not forgotten."""
    success: Literal["survived", "tracked"] = field(default="survived", metadata=NEW_SWITCH)
    """What puts a clip in AMS's successful set at an evaluation: ``survived`` (the paper:
    no early termination) or ``tracked`` (survived with the tracking thresholds met), so a
    clip the policy survives by standing still stays in the unsuccessful set."""

    def __post_init__(self) -> None:
        check_fields(self, "sampler.")
        require(
            0.0 <= self.unsuccessful_share <= 1.0,
            f"sampler.unsuccessful_share must be in [0, 1], got {self.unsuccessful_share}",
        )
        require(0.0 <= self.failure_decay < 1.0, "sampler.failure_decay must be in [0, 1)")
        # <= 1: the floor is added to a failure rate in [0, 1]; more makes the draw uniform.
        require(
            0.0 < self.min_weight <= 1.0,
            f"sampler.min_weight must be in (0, 1], got {self.min_weight}",
        )
        require(
            self.success in ("survived", "tracked"),
            f"sampler.success must be 'survived' or 'tracked', got {self.success!r}",
        )


@dataclass(frozen=True)
class StartSamplingConfig:
    """Where in its clip an episode starts (reference state initialisation).

    ``uniform`` is the paper's draw. ``adaptive`` splits each clip into bins of ``bin_s`` and
    draws a bin with probability proportional to its smoothed failure rate plus a uniform
    floor, so hard moments of a clip (the take-off of a jump) are practised more: the
    failure-binned adaptive sampling of BeyondMimic / mjlab's tracking task.
    """

    mode: Literal["uniform", "adaptive"] = "uniform"
    """``uniform`` (paper) or ``adaptive`` (failure-binned)."""
    bin_s: float = 1.0
    """Bin width (s) over which failures are counted."""
    decay: float = 0.99
    """Per-episode decay of a bin's failure and attempt counts (forgets solved bins)."""
    uniform_share: float = 0.2
    """Share of the probability spread uniformly over all bins, so no moment is starved."""

    def __post_init__(self) -> None:
        check_fields(self, "start_sampling.")
        require(
            self.mode in ("uniform", "adaptive"),
            f"start_sampling.mode must be 'uniform' or 'adaptive', got {self.mode!r}",
        )
        require(
            math.isfinite(self.bin_s) and 0.05 <= self.bin_s <= 60.0,
            f"start_sampling.bin_s must be in [0.05, 60] s, got {self.bin_s}",
        )
        require(
            0.0 < self.decay <= 1.0, f"start_sampling.decay must be in (0, 1], got {self.decay}"
        )
        require(
            0.0 <= self.uniform_share <= 1.0,
            f"start_sampling.uniform_share must be in [0, 1], got {self.uniform_share}",
        )


class ClipSampler(Protocol):
    def sample(self, num: int, rng: np.random.Generator) -> np.ndarray:
        """``num`` clip ids."""


class _SamplerBase:
    name = "base"

    def __init__(
        self,
        num_clips: int,
        config: SamplerConfig | None = None,
        clip_weights: np.ndarray | None = None,
    ):
        if num_clips < 1:
            raise ValueError(f"a sampler needs at least one clip, got {num_clips}")
        self.num_clips = num_clips
        self.clip_weights = _checked_weights(clip_weights, num_clips)
        """None (every clip alike), or (num_clips,) integer weights >= 1 from the clip set
        (``SET*N``): a clip of weight N is drawn as if it were N clips."""
        self.draws = np.zeros(num_clips, dtype=np.int64)
        self.episode_failures = np.zeros(num_clips, dtype=np.int64)
        self.episodes = np.zeros(num_clips, dtype=np.int64)
        # One row per full-set evaluation: iteration and which clips survived.
        self.evaluations: list[dict[str, Any]] = []

    def record_episodes(self, clip_ids: np.ndarray, failed: np.ndarray) -> None:
        np.add.at(self.episodes, clip_ids, 1)
        np.add.at(self.episode_failures, clip_ids, np.asarray(failed, dtype=np.int64))

    def update_from_evaluation(self, survived: np.ndarray, iteration: int) -> None:
        survived = np.asarray(survived, dtype=bool)
        if survived.shape != (self.num_clips,):
            raise ValueError(f"survived must have shape ({self.num_clips},), got {survived.shape}")
        self.evaluations.append(
            {"iteration": int(iteration), "survived": np.flatnonzero(survived).tolist()}
        )

    def stats(self) -> dict[str, float]:
        return {}

    def state_dict(self) -> dict[str, Any]:
        state = {
            "name": self.name,
            "num_clips": self.num_clips,
            "draws": self.draws.tolist(),
            "episodes": self.episodes.tolist(),
            "episode_failures": self.episode_failures.tolist(),
            "evaluations": self.evaluations,
        }
        if self.clip_weights is not None:  # absent for unweighted sets: older states match
            state["clip_weights"] = self.clip_weights.tolist()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("name") != self.name or state.get("num_clips") != self.num_clips:
            raise ValueError(
                f"sampler state is for {state.get('name')!r} over {state.get('num_clips')} clips; "
                f"this run uses {self.name!r} over {self.num_clips}"
            )
        mine = None if self.clip_weights is None else self.clip_weights.tolist()
        if state.get("clip_weights") != mine:
            raise ValueError(
                f"sampler state has clip weights {state.get('clip_weights')}; this run's clip "
                f"set has {mine}"
            )
        self.draws = np.asarray(state["draws"], dtype=np.int64)
        self.episodes = np.asarray(state["episodes"], dtype=np.int64)
        self.episode_failures = np.asarray(state["episode_failures"], dtype=np.int64)
        self.evaluations = list(state["evaluations"])


class UniformClipSampler(_SamplerBase):
    """Every clip equally likely, drawn with replacement (the paper's baseline)."""

    name = "uniform"

    def sample(self, num: int, rng: np.random.Generator) -> np.ndarray:
        if self.clip_weights is None:
            ids = rng.integers(0, self.num_clips, size=num)
        else:
            p = self.clip_weights / self.clip_weights.sum()
            ids = rng.choice(self.num_clips, size=num, p=p)
        np.add.at(self.draws, ids, 1)
        return ids


class AdaptiveMotionSampler(_SamplerBase):
    """AMS (paper Sec. III-C): clips live in an unsuccessful set U or a successful set S.

    All clips start in U. A share ``unsuccessful_share`` (0.7) of episodes comes from U, the
    rest from S; inside a set clips are drawn uniformly without re-drawing until the set is used
    up (a shuffled deck per set, reshuffled when empty). When one set is empty every episode
    comes from the other. ``update_from_evaluation`` reclassifies: a clip tracked to its end
    without early termination goes to S, any other to U; both decks are then dealt anew.
    """

    name = "ams"

    def __init__(
        self,
        num_clips: int,
        config: SamplerConfig | None = None,
        clip_weights: np.ndarray | None = None,
    ):
        super().__init__(num_clips, config, clip_weights)
        self.unsuccessful_share = (config or SamplerConfig()).unsuccessful_share
        self.successful = np.zeros(num_clips, dtype=bool)
        self.decks: dict[str, list[int]] = {"unsuccessful": [], "successful": []}

    def members(self, which: str) -> np.ndarray:
        mask = self.successful if which == "successful" else ~self.successful
        return np.flatnonzero(mask)

    def sample(self, num: int, rng: np.random.Generator) -> np.ndarray:
        has_u = bool((~self.successful).any())
        has_s = bool(self.successful.any())
        out = np.empty(num, dtype=np.int64)
        from_unsuccessful = rng.random(num) < self.unsuccessful_share
        for i in range(num):
            use_u = (from_unsuccessful[i] and has_u) or not has_s
            which = "unsuccessful" if use_u else "successful"
            deck = self.decks[which]
            if not deck:
                members = self.members(which)
                if self.clip_weights is not None:  # a clip of weight N: N cards of the deck
                    members = np.repeat(members, self.clip_weights[members])
                deck.extend(rng.permutation(members).tolist())
            out[i] = deck.pop()
        np.add.at(self.draws, out, 1)
        return out

    def update_from_evaluation(self, survived: np.ndarray, iteration: int) -> None:
        super().update_from_evaluation(survived, iteration)
        self.successful = np.asarray(survived, dtype=bool).copy()
        self.decks = {"unsuccessful": [], "successful": []}

    def stats(self) -> dict[str, float]:
        num_s = int(self.successful.sum())
        return {"ams/unsuccessful": self.num_clips - num_s, "ams/successful": num_s}

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["successful"] = np.flatnonzero(self.successful).tolist()
        state["decks"] = {k: list(v) for k, v in self.decks.items()}
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.successful = np.zeros(self.num_clips, dtype=bool)
        self.successful[np.asarray(state["successful"], dtype=np.int64)] = True
        self.decks = {k: list(v) for k, v in state["decks"].items()}


class PrioritizedClipSampler(_SamplerBase):
    """Clips drawn in proportion to their recent failure rate plus a floor.

    Each clip's failure rate is an exponential moving average over its episodes (decay
    ``failure_decay`` per episode), starting at 1 so unseen clips are tried early; the weight
    ``failure_rate + min_weight`` keeps solved clips in the mix so they are not forgotten.
    """

    name = "prioritized"

    def __init__(
        self,
        num_clips: int,
        config: SamplerConfig | None = None,
        clip_weights: np.ndarray | None = None,
    ):
        super().__init__(num_clips, config, clip_weights)
        config = config or SamplerConfig()
        self.failure_decay = config.failure_decay
        self.min_weight = config.min_weight
        self.failure_rate = np.ones(num_clips)

    def weights(self) -> np.ndarray:
        raw = self.failure_rate + self.min_weight
        if self.clip_weights is not None:
            raw = raw * self.clip_weights
        return raw / raw.sum()

    def sample(self, num: int, rng: np.random.Generator) -> np.ndarray:
        ids = rng.choice(self.num_clips, size=num, p=self.weights())
        np.add.at(self.draws, ids, 1)
        return ids

    def record_episodes(self, clip_ids: np.ndarray, failed: np.ndarray) -> None:
        super().record_episodes(clip_ids, failed)
        # Sequential on purpose: a clip ending twice in one step updates twice.
        for clip, fail in zip(np.asarray(clip_ids), np.asarray(failed, dtype=float), strict=True):
            self.failure_rate[clip] += (1.0 - self.failure_decay) * (fail - self.failure_rate[clip])

    def stats(self) -> dict[str, float]:
        return {"sampler/max_weight": float(self.weights().max() * self.num_clips)}

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["failure_rate"] = self.failure_rate.tolist()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.failure_rate = np.asarray(state["failure_rate"], dtype=float)


SAMPLERS: dict[str, type[_SamplerBase]] = {
    "uniform": UniformClipSampler,
    "ams": AdaptiveMotionSampler,
    "prioritized": PrioritizedClipSampler,
}


def make_sampler(
    config: SamplerConfig, num_clips: int, clip_weights: np.ndarray | None = None
) -> _SamplerBase:
    """The sampler ``config.name`` over ``num_clips`` clips (``clip_weights``: see
    :attr:`_SamplerBase.clip_weights`)."""
    return SAMPLERS[config.name](num_clips, config, clip_weights)


MAX_CLIP_WEIGHT = 1000
"""A clip set weight above this is a typo: AMS's deck holds that many cards of the clip."""


def _checked_weights(weights: np.ndarray | None, num_clips: int) -> np.ndarray | None:
    if weights is None:
        return None
    out = np.asarray(weights)
    if out.shape != (num_clips,) or not np.issubdtype(out.dtype, np.integer):
        raise ValueError(f"clip weights must be {num_clips} integers, got {weights!r}")
    if out.min() < 1 or out.max() > MAX_CLIP_WEIGHT:
        raise ValueError(f"clip weights must be in [1, {MAX_CLIP_WEIGHT}], got {out.tolist()}")
    return None if (out == 1).all() else out.astype(np.int64)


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
