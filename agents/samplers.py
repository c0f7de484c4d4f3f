"""Clip samplers, chosen by name: ``uniform``, ``ams`` (the paper's Adaptive Motion Sampling)
and ``prioritized`` (failure-weighted, as PHC / ProtoMotions do).

Every sampler has ``sample(num, rng)`` (the env's reset hook), ``record_episodes(clip_ids,
failed)`` (told after every step which episodes ended and whether by early termination),
``update_from_evaluation(survived, iteration)`` (told the result of a full-set evaluation),
``stats()`` (numbers for the metrics table) and ``state_dict`` / ``load_state_dict`` (saved in
checkpoints as plain JSON, so a resumed run draws exactly what it would have drawn).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadmimic.agents.config import SamplerConfig


class _SamplerBase:
    name = "base"

    def __init__(self, num_clips: int):
        if num_clips < 1:
            raise ValueError(f"a sampler needs at least one clip, got {num_clips}")
        self.num_clips = num_clips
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
        return {
            "name": self.name,
            "num_clips": self.num_clips,
            "draws": self.draws.tolist(),
            "episodes": self.episodes.tolist(),
            "episode_failures": self.episode_failures.tolist(),
            "evaluations": self.evaluations,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("name") != self.name or state.get("num_clips") != self.num_clips:
            raise ValueError(
                f"sampler state is for {state.get('name')!r} over {state.get('num_clips')} clips; "
                f"this run uses {self.name!r} over {self.num_clips}"
            )
        self.draws = np.asarray(state["draws"], dtype=np.int64)
        self.episodes = np.asarray(state["episodes"], dtype=np.int64)
        self.episode_failures = np.asarray(state["episode_failures"], dtype=np.int64)
        self.evaluations = list(state["evaluations"])


class UniformClipSampler(_SamplerBase):
    """Every clip equally likely, drawn with replacement (the paper's baseline)."""

    name = "uniform"

    def __init__(self, num_clips: int, config: SamplerConfig | None = None):
        super().__init__(num_clips)

    def sample(self, num: int, rng: np.random.Generator) -> np.ndarray:
        ids = rng.integers(0, self.num_clips, size=num)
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

    def __init__(self, num_clips: int, config: SamplerConfig | None = None):
        super().__init__(num_clips)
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
                deck.extend(rng.permutation(self.members(which)).tolist())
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

    def __init__(self, num_clips: int, config: SamplerConfig | None = None):
        super().__init__(num_clips)
        config = config or SamplerConfig()
        self.failure_decay = config.failure_decay
        self.min_weight = config.min_weight
        self.failure_rate = np.ones(num_clips)

    def weights(self) -> np.ndarray:
        raw = self.failure_rate + self.min_weight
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


def make_sampler(config: SamplerConfig, num_clips: int) -> _SamplerBase:
    """The sampler ``config.name`` over ``num_clips`` clips."""
    return SAMPLERS[config.name](num_clips, config)
