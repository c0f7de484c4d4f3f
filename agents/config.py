"""Frozen, validated configuration of a training run, overridden by dotted keys.

``TrainConfig`` holds the task (the env's default :class:`TaskConfig` unless overridden), the
PPO settings, the clip sampler and the evaluation. A run directory stores it as JSON;
:func:`train_config` builds one from a partial dict plus ``key=value`` overrides, so a config
file only has to say what differs from the defaults.

Each field says why it has its value; what the values measured on this machine (learner
cost per env step, time to learn the trot, the KL with a constant rate) is in README
("Training and evaluation", "Results") and in the output of ``bench perf learn``.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from quadmimic.agents.recipes import RECIPES, recipe_overrides
from quadmimic.assets.validation import bounded, check_fields
from quadmimic.envs.config import (
    MAX_NUM_ENVS,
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

# The bounds of the run's numbers, each with why (printed in the error a bad value raises).
MAX_LAYER_SIZE = 4096
"""Units of a hidden layer: a 4096² layer is 16.8 M weights, 64 MB with its Adam state."""
MAX_LAYERS = 16
"""Hidden layers: deeper MLPs do not train with PPO's few gradient steps."""
MAX_SAMPLES_PER_ITERATION = 1 << 20
"""ppo.n_steps × num_envs: the rollout buffer holds every sample's observation (GBs)."""
MAX_ITERATIONS = 10_000_000
"""Policy iterations: 2,000 is the paper's budget; 10 M is years on this machine."""
_UNIT_RATE = bounded(0.0, 1.0, "a rate or ratio: above 1 every update diverges", lo_open=True)
_ITERATIONS = bounded(1, MAX_ITERATIONS, "iterations: 10 M is years on this machine")


@dataclass(frozen=True)
class PPOConfig:
    """stable-baselines3's PPO as this suite trains it. The paper fixes the networks, the
    entropy coefficient and 100 envs at 50 Hz; the rest are the suite's choices."""

    net_arch: tuple[int, ...] = field(
        default=(256, 256), metadata=bounded(1, MAX_LAYER_SIZE, "units per layer: memory")
    )
    """Hidden layers of the policy and of the value network, two separate networks (paper)."""
    activation: Literal["leaky_relu", "tanh", "relu", "elu"] = "leaky_relu"
    """Hidden-layer activation (paper: LeakyReLU)."""
    n_steps: int = field(default=32, metadata=bounded(2, 4096, "GAE needs a next value; memory"))
    """Steps per env and iteration: 32 x 100 envs = 3,200 samples per update, so the policy
    is updated many times per 500-step episode (GAE bootstraps across the cut)."""
    batch_size: int = field(
        default=800, metadata=bounded(1, MAX_SAMPLES_PER_ITERATION, "samples: memory")
    )
    """Minibatch size: 4 minibatches per iteration. Few, large minibatches keep the learner's
    cost per env step small beside the rollout's on a CPU (README: ``bench perf learn``)."""
    n_epochs: int = field(default=5, metadata=bounded(1, 100, "passes: more overfits a batch"))
    """Passes over each iteration's samples: 20 gradient steps per iteration, not SB3's
    default 10 epochs of 64-sample minibatches, whose learner would dominate the wall time."""
    learning_rate: float = field(default=3e-4, metadata=_UNIT_RATE)
    """Adam step size, the common PPO value; with ``adaptive_kl`` the first update's rate."""
    learning_rate_schedule: Literal["constant", "adaptive_kl"] = "adaptive_kl"
    """``adaptive_kl``: the rate follows each update's KL (rsl_rl's rule, all of it in
    :class:`~quadmimic.agents.ppo.AdaptiveKLRate`), because with a constant rate the KL of an
    update grows as the policy's σ shrinks late in training; ``constant``: SB3's fixed rate."""
    desired_kl: float = field(default=0.01, metadata=_UNIT_RATE)
    """The KL per update that ``adaptive_kl`` steers to (rsl_rl's default)."""
    gamma: float = field(default=0.95, metadata=bounded(0.0, 1.0, "a discount", lo_open=True))
    """Discount: a horizon of about 20 control steps (0.4 s) is enough for a dense per-step
    tracking reward. A common imitation value, not tuned here."""
    gae_lambda: float = field(default=0.95, metadata=bounded(0.0, 1.0, "GAE λ", lo_open=True))
    """GAE λ, the common PPO value; not tuned here."""
    clip_range: float = field(default=0.2, metadata=_UNIT_RATE)
    """PPO's ratio clip, the common value; not tuned here."""
    ent_coef: float = field(
        default=1e-4, metadata=bounded(0.0, 1.0, "above 1 the entropy outweighs the return")
    )
    """Entropy bonus (paper)."""
    vf_coef: float = field(default=0.5, metadata=bounded(0.0, 10.0, "the value loss's weight"))
    """Weight of the value loss (SB3's default; the two networks share only the optimizer)."""
    max_grad_norm: float = field(
        default=1.0, metadata=bounded(0.0, 1e3, "a gradient clip", lo_open=True)
    )
    """Gradient norm clip: bounds an update whose minibatch is dominated by a few large
    errors (falls)."""
    log_std_init: float = field(
        default=-1.0,
        metadata=bounded(-10.0, 2.0, "σ from 4.5e-5 to 7.4 rad: beyond, exp overflows or dies"),
    )
    """Initial log σ of the Gaussian policy: σ = e⁻¹ ≈ 0.37 rad, exploration on the scale of
    the joint ranges without saturating at their bounds. Not tuned here."""
    target_kl: float | None = field(default=None, metadata=_UNIT_RATE)
    """SB3's early stop of an update's epochs at this KL; None: off, ``adaptive_kl`` already
    steers the KL through the rate."""
    normalize_observations: bool = True
    """Normalise observations by running mean and variance (SB3 ``VecNormalize``): the CoM in
    the origin frame and the joint velocities differ by orders of magnitude."""

    def __post_init__(self) -> None:
        check_fields(self, "ppo.")
        require(
            1 <= len(self.net_arch) <= MAX_LAYERS,
            f"ppo.net_arch must have 1 to {MAX_LAYERS} layers, got {self.net_arch}",
        )


POLICY_PRECISIONS = ("float32", "float64")
"""What a deterministic policy computes in: float32 as it trains, or float64, which an exported
float64 graph reproduces bit for bit (``bench eval --precision``, ``bench export --precision``)."""


@dataclass(frozen=True)
class EvalConfig:
    """Full-set evaluation during training and the ``tracked`` thresholds.

    ``interval`` is AMS's K (paper: 200 policy iterations); the evaluation runs for every
    sampler so that failed-clip curves compare like with like. A clip is ``survived`` if it
    reaches its end without early termination (the paper's success) and ``tracked`` if, in
    addition, its mean CoM, orientation and feet errors are under the thresholds: with
    contact-only termination a policy that stands still "survives" a walking clip.
    """

    interval: int = field(default=200, metadata=_ITERATIONS)
    """Iterations between full-set evaluations: AMS's K (paper: 200)."""
    com_threshold: float = field(
        default=0.1, metadata=bounded(0.0, 10.0, "m: farther is lost", lo_open=True)
    )
    """Tracked: mean CoM distance under this (m), a tenth of the distance a 1 m/s clip covers
    per second, while a policy that stays behind is off by metres."""
    orientation_threshold: float = field(
        default=0.3, metadata=bounded(0.0, math.pi, "rad: a rotation is at most π", lo_open=True)
    )
    """Tracked: mean geodesic angle of the base under this (rad, about 17°): loose for a policy
    that follows a turn a little late, tight against one that does not turn at all."""
    feet_threshold: float = field(
        default=0.1, metadata=bounded(0.0, 10.0, "m: farther is lost", lo_open=True)
    )
    """Tracked: mean foot distance under this (m), half the stride of a 0.5 m/s trot."""
    max_envs: int = field(default=128, metadata=bounded(1, MAX_NUM_ENVS, "envs: memory"))
    """Envs stepped at once; more clips run in waves. Covers the smoke and nightly sets in one
    wave and bounds memory for the paper's 701 clips."""

    def __post_init__(self) -> None:
        check_fields(self, "eval.")


@dataclass(frozen=True)
class TrainConfig:
    """One training run: env, clips, backend, PPO, sampler, evaluation, budget."""

    env: str = "a1_imitation"
    """A registered env (:data:`quadmimic.envs.registry.ENVIRONMENTS`): its default task is
    where the ``task`` section starts (the ablations are envs)."""
    recipe: str = field(default="paper", metadata=NEW_SWITCH)
    """The named bundle of settings this run started from (:mod:`quadmimic.agents.recipes`):
    ``paper`` is the paper's setup; the explicit keys of a config override the recipe's."""
    clips: str = "paper"
    """The training clips, a clip set (:mod:`quadmimic.assets.motions.clipsets`): the paper's
    701 clips by default; presets name smaller sets."""
    backend: str = "mujoco"
    """Physics engine to train on: MuJoCo steps the whole batch in one call on a thread pool."""
    num_envs: int = field(default=100, metadata=bounded(1, MAX_NUM_ENVS, "envs: memory"))
    """Envs stepped together (paper: 100)."""
    iterations: int = field(default=2000, metadata=_ITERATIONS)
    """Policy iterations (each ``ppo.n_steps`` x ``num_envs`` env steps); presets set theirs."""
    seed: int = field(default=0, metadata=bounded(0, 2**32 - 1, "numpy's seeds are uint32"))
    """Seeds the envs, torch and numpy: equal configs train equal runs."""
    torch_threads: int = field(default=1, metadata=bounded(1, 256, "threads"))
    """Torch threads of the learner: the rollout needs the other core (README: a second
    thread does not speed training up end to end)."""
    checkpoint_every: int = field(default=50, metadata=_ITERATIONS)
    """Iterations between checkpoints: a killed run loses at most this many, and evaluations
    at fractions of the budget pick the checkpoint at or before their iteration."""
    record_clips: tuple[str, ...] = ()
    """Clips (names or motion types) whose rollouts the final evaluation stores for Rerun."""
    task: TaskConfig = field(default_factory=TaskConfig)
    """The task, from the env's default (:func:`train_config`)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """The learner."""
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    """Which clip each training episode imitates (AMS by default: the paper's method)."""
    eval: EvalConfig = field(default_factory=EvalConfig)
    """The evaluations during training, and what counts as tracked."""

    def __post_init__(self) -> None:
        check_fields(self, "")
        require(
            self.env in ENVIRONMENTS,
            f"env must be one of {sorted(ENVIRONMENTS)}, got {self.env!r}",
        )
        require(
            self.recipe in RECIPES,
            f"recipe must be one of {sorted(RECIPES)}, got {self.recipe!r}",
        )
        require(bool(self.clips), "clips must name a clip set")
        require(
            self.task.reward.maximum > 0,
            "task.reward.com_weight, orientation_weight and feet_weight are all 0: the reward "
            "is constant and training would learn nothing; give at least one a weight > 0",
        )
        require(
            self.steps_per_iteration <= MAX_SAMPLES_PER_ITERATION,
            f"ppo.n_steps × num_envs ({self.steps_per_iteration}) must be <= "
            f"{MAX_SAMPLES_PER_ITERATION} (memory: the rollout buffer holds every sample)",
        )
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
    """Content address of a config: equal configs, equal hashes (grids reuse finished runs)."""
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
    "POLICY_PRECISIONS",
    "EvalConfig",
    "PPOConfig",
    "SamplerConfig",
    "TrainConfig",
    "config_hash",
    "load_config_text",
    "save_config",
    "train_config",
]
