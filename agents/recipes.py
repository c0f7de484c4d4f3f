"""Named training recipes: bundles of dotted config keys, as data.

``paper`` is the paper's setup, bit for bit: it sets nothing, so its runs keep the content
hashes they had before recipes existed. ``tracking`` is the suite's recipe for policies that
follow their references rather than merely survive them; each of its keys is a documented
switch of :class:`~quadmimic.envs.config.TaskConfig` or
:class:`~quadmimic.envs.sampling.SamplerConfig`, and ``bench perf ablation`` measures each
one switched off alone (:data:`LEVERS`). A key given explicitly (``-o key=value`` or a
config file) wins over the recipe's.

``task.reward.feet_weight`` 0.6 instead of the paper's 0.15: with the other switches on, the
policies met the CoM and orientation thresholds of ``tracked`` on most clips while the mean
foot distance sat just above its 0.1 m; 0.15 of a 1.35 maximum gave the feet too little
pull.

``num_envs`` 200 with ``ppo.batch_size`` 1600 and ``eval.interval`` 100 instead of 100, 800
and 200: twice the samples per update in the same number of minibatches (4), so each
gradient step averages over twice as many episodes of as many clips, at the same learner cost
per env step; AMS still reclassifies the clips after the same number of env steps as the
paper's K = 200 (100 iterations of 6,400 samples). With 100 envs the tracked-clip count
peaked at 18 of 19 within 30 min in two seeds; with 200 it reached 19 in both (README).
The larger batch of PPO at scale: rsl_rl and mjlab train with thousands of envs.

``randomized`` is the paper's setup with domain randomisation on
(:data:`~quadmimic.envs.randomization.RANDOMIZED`, whose comments give each range's reason);
the ``robustness`` experiment compares it with ``paper`` on a friction x push x latency grid.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from quadmimic.envs.config import ConfigError
from quadmimic.envs.randomization import RANDOMIZED

TRACKING: Mapping[str, Any] = MappingProxyType(
    {
        "task.termination.com_error": 0.5,
        "task.termination.orientation_error": 1.0,
        "task.observation_frame": "heading",
        "task.start_sampling.mode": "adaptive",
        "sampler.success": "tracked",
        "task.reward.feet_weight": 0.6,
        "num_envs": 200,
        "ppo.batch_size": 1600,
        "eval.interval": 100,
    }
)

RECIPES: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {"paper": MappingProxyType({}), "tracking": TRACKING, "randomized": RANDOMIZED}
)

# Each lever of the suite's recipe and the value that switches it off (the paper's), for
# ablations: the recipe with one of these applied is "the recipe without that lever".
LEVERS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        "tracking_termination": {
            "task.termination.com_error": None,
            "task.termination.orientation_error": None,
        },
        "heading_frame": {"task.observation_frame": "world"},
        "adaptive_start": {"task.start_sampling.mode": "uniform"},
        "ams_on_tracked": {"sampler.success": "survived"},
        "feet_weight": {"task.reward.feet_weight": 0.15},
        "batch_200_envs": {"num_envs": 100, "ppo.batch_size": 800, "eval.interval": 200},
    }
)


def recipe_overrides(name: str) -> dict[str, Any]:
    """The dotted keys of recipe ``name``."""
    if name not in RECIPES:
        raise ConfigError(f"unknown recipe {name!r} (known: {', '.join(RECIPES)})")
    return dict(RECIPES[name])
