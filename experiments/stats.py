"""Mean and 95 % t-interval across seeds: the one statistic results are reported with."""

from __future__ import annotations

import math

import numpy as np

# Two-sided 95 % Student t quantiles by degrees of freedom (no scipy dependency for 30 numbers).
T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
       2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
       2.060, 2.056, 2.052, 2.048, 2.045, 2.042]  # fmt: skip


def mean_ci(values) -> tuple[float, float]:
    """Mean and the half-width of its 95 % t-interval (nan half-width for one value)."""
    x = np.asarray([v for v in values if v is not None and not math.isnan(v)], dtype=float)
    if len(x) == 0:
        return math.nan, math.nan
    if len(x) == 1:
        return float(x[0]), math.nan
    t = T95[min(len(x) - 2, len(T95) - 1)]
    return float(x.mean()), float(t * x.std(ddof=1) / math.sqrt(len(x)))
