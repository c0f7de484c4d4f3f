"""The one check every frozen config and spec uses, its error, and the mark of new switches."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

# Field metadata for a switch added after runs were first content-addressed: while the field
# holds its default it is left out of the config hash (``quadmimic.envs.config.hash_dict``),
# so every earlier run keeps its hash.
NEW_SWITCH = {"omit_default_from_hash": True}


class ConfigError(ValueError):
    """A configuration key or value is wrong."""


def require(condition: bool, message: str, error: type[ValueError] = ConfigError) -> None:
    """Raise ``error(message)`` unless ``condition``: the one check every frozen config uses."""
    if not condition:
        raise error(message)


def require_numbers(
    where: str,
    values: Mapping[str, Any],
    *,
    minimum: float | None = None,
    error: type[ValueError] = ConfigError,
) -> None:
    """Every value must be a finite int or float (not a bool), and >= ``minimum`` if given.

    ``where`` prefixes the message, e.g. ``RetargetConfig: cutoff_hz must be a number``.
    """
    for key, value in values.items():
        require(
            not isinstance(value, bool) and isinstance(value, (int, float)),
            f"{where}: {key} must be a number, got {value!r}",
            error,
        )
        require(math.isfinite(value), f"{where}: {key} must be finite, got {value}", error)
        if minimum is not None:
            require(value >= minimum, f"{where}: {key} must be >= {minimum}, got {value}", error)
