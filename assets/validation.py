"""The one check every frozen config and spec uses, its error, and the mark of new switches."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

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


@dataclass(frozen=True)
class Bound:
    """The physical range of one number, and why it is that range (shown in the error)."""

    lo: float
    hi: float
    why: str
    lo_open: bool = False
    hi_open: bool = False

    def text(self) -> str:
        """``[lo, hi]`` / ``(lo, hi]`` …, as the error messages print it."""
        return (
            f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        )


def bounded(
    lo: float,
    hi: float,
    why: str,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    **metadata: Any,
) -> dict[str, Any]:
    """Field metadata: the value (every item, for a tuple) must be finite and in [lo, hi].

    ``check_fields`` reads it; other metadata (``NEW_SWITCH``'s key) passes through, and
    ``hash_dict`` ignores the bound, so bounding a field never changes a config's hash.
    """
    return {"bound": Bound(lo, hi, why, lo_open, hi_open), **metadata}


def shown(value: Any, limit: int = 40) -> str:
    """``repr(value)`` short enough for a one-line error (a 10**400 or a megabyte string)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**15:
        digits = len(str(abs(value)))
        return f"{'-' if value < 0 else ''}{str(abs(value))[0]}e+{digits - 1} (an integer)"
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 3]}... ({len(text)} characters)"


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))


def require_finite_range(
    name: str,
    value: Any,
    lo: float,
    hi: float,
    why: str,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    error: type[ValueError] = ConfigError,
) -> None:
    """``value`` must be a finite number (not a bool) in ``[lo, hi]`` (open ends as asked).

    The message names ``name`` (a dotted key or a file), the bound and ``why`` it holds,
    e.g. ``num_envs must be in [1, 16384] (memory: ...), got 100000000``.
    """
    bound = Bound(lo, hi, why, lo_open, hi_open)
    require(_is_number(value), f"{name} must be a number, got {shown(value)}", error)
    # float() first: a huge Python int (10**400) makes math.isfinite raise OverflowError.
    try:
        as_float = float(value)
    except OverflowError:
        as_float = math.inf
    require(math.isfinite(as_float), f"{name} must be finite, got {shown(value)}", error)
    inside = (lo < as_float if lo_open else lo <= as_float) and (
        as_float < hi if hi_open else as_float <= hi
    )
    require(inside, f"{name} must be in {bound.text()} ({why}), got {shown(value)}", error)


def check_fields(config: Any, prefix: str = "", error: type[ValueError] = ConfigError) -> None:
    """Every float of a config dataclass is finite, every ``bounded`` field in its range.

    Called first in each config's ``__post_init__``, so the checks after it compare numbers,
    not whatever a caller passed. ``None`` passes (optional fields say so in their type).
    """
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        name = f"{prefix}{f.name}"
        bound = f.metadata.get("bound")
        items = value if isinstance(value, tuple) else (value,)
        for item in items:
            if item is None:
                continue
            if bound is not None:
                require_finite_range(
                    name,
                    item,
                    bound.lo,
                    bound.hi,
                    bound.why,
                    lo_open=bound.lo_open,
                    hi_open=bound.hi_open,
                    error=error,
                )
            elif isinstance(item, float):
                require(math.isfinite(item), f"{name} must be finite, got {item!r}", error)
