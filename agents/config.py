"""Frozen, validated configuration of a training run, overridden by dotted keys.

``TrainConfig`` holds the task (the env's default :class:`TaskConfig` unless overridden), the
PPO settings, the clip sampler and the evaluation. A run directory stores it as JSON;
:func:`train_config` builds one from a partial dict plus ``key=value`` overrides, so a config
file only has to say what differs from the defaults.

PPO settings: the paper fixes [256, 256] LeakyReLU networks, entropy coefficient 1e-4 and 100
environments at 50 Hz; the others are ours. Measured on this 2-core machine (``bench perf
learn``, README "Results"):
- ``n_epochs`` 5 × ``batch_size`` 800 (4 minibatches of the 3,200 samples an iteration gives
  with ``n_steps`` 32 × 100 envs): the learner costs ×6 less per env step than SB3's
  default 10 × 64, and the 0.5 m/s trot benchmark is reached in under 1 M env steps.
- ``learning_rate_schedule`` ``adaptive_kl`` (target KL 0.01, from 3e-4): with a constant
  3e-4 a 60 min AMS run on the ``nightly`` clips let the KL of an update climb to 1–7 as the
  policy's σ shrank to 0.05, and clips surviving the evaluation fell from 11/19 to 2/19.
- ``torch_threads`` 1: with the other core busy, 2 threads made the update 2.1× slower
  (322 vs 153 µs per env step); on an idle machine they made it 1.5× faster (51 vs 74 µs)
  but training no faster end to end (5,435 vs 5,486 steps/s: the rollout shares the cores).
- observations normalised by running mean and variance (SB3 ``VecNormalize``): the CoM in
  the origin frame and joint velocities differ by orders of magnitude.
Not tuned here (common PPO values for dense per-step imitation rewards): ``gamma`` =
``gae_lambda`` = 0.95, ``clip_range`` 0.2, ``log_std_init`` −1 (σ ≈ 0.37 rad).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from quadmimic.agents.recipes import RECIPES, recipe_overrides
from quadmimic.envs.config import (
    NEW_SWITCH,
    ConfigError,
    TaskConfig,
    from_dict,
    hash_dict,
    keys,
    override,
    require,
    to_dict,
)
from quadmimic.envs.registry import ENVIRONMENTS, default_config
from quadmimic.envs.sampling import SamplerConfig


@dataclass(frozen=True)
class PPOConfig:
    net_arch: tuple[int, ...] = (256, 256)
    activation: Literal["leaky_relu", "tanh", "relu", "elu"] = "leaky_relu"
    n_steps: int = 32
    batch_size: int = 800
    n_epochs: int = 5
    learning_rate: float = 3e-4  # the initial rate when adaptive
    # "adaptive_kl" (rsl_rl's rule): after each update, lr ÷ 1.5 if the KL exceeded
    # 2 × desired_kl, × 1.5 if it stayed under desired_kl / 2, within [1e-5, 1e-2].
    learning_rate_schedule: Literal["constant", "adaptive_kl"] = "adaptive_kl"
    desired_kl: float = 0.01
    gamma: float = 0.95
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 1e-4
    vf_coef: float = 0.5
    max_grad_norm: float = 1.0
    log_std_init: float = -1.0
    target_kl: float | None = None
    normalize_observations: bool = True

    def __post_init__(self) -> None:
        require(
            len(self.net_arch) >= 1 and all(n >= 1 for n in self.net_arch),
            f"ppo.net_arch must be positive layer sizes, got {self.net_arch}",
        )
        for name in ("n_steps", "batch_size", "n_epochs"):
            require(getattr(self, name) >= 1, f"ppo.{name} must be >= 1")
        require(self.n_steps >= 2, "ppo.n_steps must be >= 2 (GAE needs a next value)")
        for name in ("learning_rate", "clip_range", "max_grad_norm"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, f"ppo.{name} must be > 0, got {value}")
        for name in ("gamma", "gae_lambda"):
            value = getattr(self, name)
            require(0.0 < value <= 1.0, f"ppo.{name} must be in (0, 1], got {value}")
        require(self.ent_coef >= 0 and self.vf_coef >= 0, "ppo.ent_coef/vf_coef must be >= 0")
        require(math.isfinite(self.log_std_init), "ppo.log_std_init must be finite")
        require(self.target_kl is None or self.target_kl > 0, "ppo.target_kl must be > 0 or None")
        require(self.desired_kl > 0, f"ppo.desired_kl must be > 0, got {self.desired_kl}")


@dataclass(frozen=True)
class EvalConfig:
    """Full-set evaluation during training and the ``tracked`` thresholds.

    ``interval`` is AMS's K (paper: 200 policy iterations); the evaluation runs for every
    sampler so that failed-clip curves compare like with like. A clip is ``survived`` if it
    reaches its end without early termination (the paper's success) and ``tracked`` if, in
    addition, its mean CoM, orientation and feet errors are under the thresholds: with
    contact-only termination a policy that stands still "survives" a walking clip.
    """

    interval: int = 200
    com_threshold: float = 0.1  # m, mean CoM distance
    orientation_threshold: float = 0.3  # rad, mean geodesic angle
    feet_threshold: float = 0.1  # m, mean foot distance
    max_envs: int = 128  # envs stepped at once; more clips run in waves

    def __post_init__(self) -> None:
        require(self.interval >= 1, f"eval.interval must be >= 1, got {self.interval}")
        for name in ("com_threshold", "orientation_threshold", "feet_threshold"):
            require(getattr(self, name) > 0, f"eval.{name} must be > 0")
        require(self.max_envs >= 1, "eval.max_envs must be >= 1")


@dataclass(frozen=True)
class TrainConfig:
    """One training run: env, clips, backend, PPO, sampler, evaluation, budget."""

    env: str = "a1_imitation"
    recipe: str = field(default="paper", metadata=NEW_SWITCH)
    """The named bundle of settings this run started from (:mod:`quadmimic.agents.recipes`):
    ``paper`` is the paper's setup; the explicit keys of a config override the recipe's."""
    clips: str = "paper"  # a dataset name, a clip directory or file, or a built-in set
    backend: str = "mujoco"
    num_envs: int = 100
    iterations: int = 2000
    seed: int = 0
    torch_threads: int = 1
    checkpoint_every: int = 50
    record_clips: tuple[str, ...] = ()  # clip names recorded to Rerun at the final evaluation
    task: TaskConfig = field(default_factory=TaskConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    def __post_init__(self) -> None:
        require(
            self.env in ENVIRONMENTS,
            f"env must be one of {sorted(ENVIRONMENTS)}, got {self.env!r}",
        )
        require(
            self.recipe in RECIPES,
            f"recipe must be one of {sorted(RECIPES)}, got {self.recipe!r}",
        )
        require(bool(self.clips), "clips must name a clip set")
        require(self.num_envs >= 1, f"num_envs must be >= 1, got {self.num_envs}")
        require(self.iterations >= 1, f"iterations must be >= 1, got {self.iterations}")
        require(self.torch_threads >= 1, "torch_threads must be >= 1")
        require(self.checkpoint_every >= 1, "checkpoint_every must be >= 1")
        require(
            self.ppo.batch_size <= self.ppo.n_steps * self.num_envs,
            f"ppo.batch_size ({self.ppo.batch_size}) exceeds the samples per iteration "
            f"(ppo.n_steps × num_envs = {self.ppo.n_steps * self.num_envs})",
        )

    @property
    def steps_per_iteration(self) -> int:
        return self.ppo.n_steps * self.num_envs

    @property
    def total_steps(self) -> int:
        return self.iterations * self.steps_per_iteration


def _flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = tuple(value) if isinstance(value, list) else value
    return out


def train_config(
    data: Mapping[str, Any] | None = None, overrides: Mapping[str, Any] | None = None
) -> TrainConfig:
    """A config from a (partial, nested) dict and dotted overrides.

    The task section starts from the chosen env's registered default (so
    ``env=a1_imitation_current_frame`` gets its single reference frame) and the dict's and
    overrides' ``task.*`` keys apply on top.
    """
    flat = _flatten(data or {})
    flat.update(overrides or {})
    recipe = str(flat.get("recipe", "paper"))
    # The recipe's settings first; every key the caller names wins over them.
    flat = {**recipe_overrides(recipe), **flat}
    env = str(flat.pop("env", TrainConfig.env))
    if env not in ENVIRONMENTS:
        raise ConfigError(f"env must be one of {sorted(ENVIRONMENTS)}, got {env!r}")
    base = from_dict(TrainConfig, {"env": env, "task": to_dict(default_config(env))})
    # Set every key in the nested dict first and build once: cross-field checks (batch size
    # vs samples per iteration) must see the final values, not an order-dependent midpoint.
    valid = set(keys(base))
    nested = to_dict(base)
    for dotted, value in flat.items():
        if dotted not in valid:
            override(base, {dotted: value})  # raises ConfigError with suggestions
        *sections, leaf = dotted.split(".")
        target = nested
        for section in sections:
            target = target[section]
        target[leaf] = value
    return from_dict(TrainConfig, nested)


def config_hash(config: TrainConfig) -> str:
    """Content address of a config: equal configs, equal hashes (F5 reuses finished runs)."""
    text = json.dumps(hash_dict(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def save_config(config: TrainConfig) -> str:
    return json.dumps(to_dict(config), indent=2, sort_keys=True) + "\n"


def load_config_text(text: str) -> TrainConfig:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"config is not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError("config must be a JSON object")
    return train_config(data)


__all__ = [
    "EvalConfig",
    "PPOConfig",
    "SamplerConfig",
    "TrainConfig",
    "config_hash",
    "load_config_text",
    "save_config",
    "train_config",
]
