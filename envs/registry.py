"""Named environments: name -> (factory, default config), as MuJoCo Playground does.

``make("a1_imitation", motions, num_envs=32, overrides={"sim.friction": 0.3})``.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from quadmimic.assets.validation import require, require_finite_range
from quadmimic.envs.batched_env import BatchedImitationEnv
from quadmimic.envs.config import MAX_NUM_ENVS, ConfigError, TaskConfig, override
from quadmimic.envs.motion_library import MotionLibrary


@dataclass(frozen=True)
class EnvEntry:
    factory: Callable[..., BatchedImitationEnv]
    default_config: TaskConfig
    description: str


ENVIRONMENTS: dict[str, EnvEntry] = {
    "a1_imitation": EnvEntry(
        BatchedImitationEnv,
        TaskConfig(),
        "paper task: past+future reference window, offsets from the nominal pose",
    ),
    "a1_imitation_current_frame": EnvEntry(
        BatchedImitationEnv,
        TaskConfig(reference_offsets=(0.0,)),
        "observation-window ablation: the current reference frame only (paper Fig. 7 baseline)",
    ),
    "a1_imitation_action_prior": EnvEntry(
        BatchedImitationEnv,
        TaskConfig(action_mode="reference"),
        "action-prior ablation: actions are offsets from the reference joint angles",
    ),
}


def default_config(name: str) -> TaskConfig:
    return _entry(name).default_config


def make(
    name: str,
    motions: MotionLibrary,
    num_envs: int = 1,
    backend: str = "mujoco",
    overrides: Mapping[str, Any] | None = None,
    config: TaskConfig | None = None,
    **kwargs: Any,
) -> BatchedImitationEnv:
    """A batch of ``num_envs`` envs of registered env ``name`` on ``backend``."""
    # Every caller (training, evaluation, `bench perf env --num-envs`) passes through here.
    require(
        isinstance(num_envs, numbers.Integral) and not isinstance(num_envs, bool),
        f"num_envs must be an integer, got {num_envs!r}",
    )
    require_finite_range("num_envs", num_envs, 1, MAX_NUM_ENVS, "envs: memory")
    entry = _entry(name)
    cfg = override(config or entry.default_config, overrides or {})
    return entry.factory(cfg, motions, num_envs=num_envs, backend=backend, **kwargs)


def _entry(name: str) -> EnvEntry:
    if name not in ENVIRONMENTS:
        raise ConfigError(f"unknown environment {name!r} (known: {', '.join(ENVIRONMENTS)})")
    return ENVIRONMENTS[name]
