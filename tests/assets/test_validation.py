"""The one range check every number goes through: finite, in its bound, one error type."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from quadmimic.assets.validation import (
    ConfigError,
    bounded,
    check_fields,
    require_finite_range,
)


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (float("nan"), "must be finite"),
        (float("inf"), "must be finite"),
        (-float("inf"), "must be finite"),
        (10**400, "must be finite"),  # a Python int beyond a float: no OverflowError
        (True, "must be a number"),
        ("3", "must be a number"),
        (None, "must be a number"),
        (0.0, "must be in (0, 10] (why not), got 0.0"),
        (10.5, "must be in (0, 10] (why not), got 10.5"),
    ],
)
def test_require_finite_range_refuses_with_the_name_and_bound(value, text):
    with pytest.raises(ConfigError) as info:
        require_finite_range("a.key", value, 0.0, 10.0, "why not", lo_open=True)
    assert str(info.value).startswith("a.key ")
    assert text in str(info.value)


@pytest.mark.parametrize("value", [1e-12, 5, 10.0, np.float32(3.5), np.int64(7)])
def test_require_finite_range_accepts_values_inside(value):
    require_finite_range("a.key", value, 0.0, 10.0, "why not", lo_open=True)


def test_a_chosen_error_type_is_raised():
    class Other(ValueError):
        pass

    with pytest.raises(Other, match=r"file\.npz: fps must be in"):
        require_finite_range("file.npz: fps", 0.5, 1, 1000, "Hz", error=Other)


@dataclass(frozen=True)
class _Example:
    size: int = field(default=4, metadata=bounded(1, 8, "memory"))
    offsets: tuple[float, ...] = field(default=(0.0, 1.0), metadata=bounded(-2, 2, "s"))
    free: float = 1.0
    optional: float | None = field(default=None, metadata=bounded(0, 1, "share"))

    def __post_init__(self) -> None:
        check_fields(self, "ex.")


def test_check_fields_bounds_every_item_and_every_float():
    _Example()
    _Example(optional=0.5)
    with pytest.raises(ConfigError, match=r"ex\.size must be in \[1, 8\] \(memory\), got 9"):
        _Example(size=9)
    with pytest.raises(ConfigError, match=r"ex\.offsets must be in \[-2, 2\] \(s\), got 3\.0"):
        _Example(offsets=(0.0, 3.0))
    # A float field without a bound must still be finite.
    with pytest.raises(ConfigError, match=r"ex\.free must be finite, got nan"):
        _Example(free=float("nan"))
    with pytest.raises(ConfigError, match=r"ex\.optional must be in \[0, 1\]"):
        _Example(optional=2.0)
