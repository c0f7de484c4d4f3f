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
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from quadmimic.envs.config import ConfigError

TRACKING: Mapping[str, Any] = MappingProxyType(
    {
        "task.termination.com_error": 0.5,
        "task.termination.orientation_error": 1.0,
        "task.observation_frame": "heading",
        "task.start_sampling.mode": "adaptive",
        "sampler.success": "tracked",
        "task.reward.feet_weight": 0.6,
    }
)

RECIPES: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {"paper": MappingProxyType({}), "tracking": TRACKING}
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
    }
)


def recipe_overrides(name: str) -> dict[str, Any]:
    """The dotted keys of recipe ``name``."""
    if name not in RECIPES:
        raise ConfigError(f"unknown recipe {name!r} (known: {', '.join(RECIPES)})")
    return dict(RECIPES[name])
