"""Findings and the one rule that decides them: reproduced, contradicted or inconclusive.

A :class:`Finding` is declared in the catalogue before anything runs: the metric, which
variant is compared with which (or with a fixed value), the side the paper claims and the
threshold. :func:`decide_finding` turns per-seed numbers into an :class:`Effect` (the mean
difference and its 95 % interval) and a verdict:

- *reproduced*: the whole interval lies on the paper's side of the threshold;
- *contradicted*: the whole interval lies on the other side;
- *inconclusive*: the interval touches or straddles the threshold, or it cannot be formed
  (fewer than two seeds on a side).

Where every seed of a side gave the same number (zero variance, e.g. each seed tracked all
clips) the interval is that point: it decides as any interval does, exactly at the threshold
it is inconclusive, and the effect says "zero variance" so the reader sees why it is narrow.

Two variants are compared with Welch's t-interval of the difference of means (seeds of
different variants are different runs, so nothing is paired and the variances may differ);
a variant against a fixed value with the one-sample t-interval of its mean.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from quadmimic.envs.config import require

REPRODUCED = "reproduced"
CONTRADICTED = "contradicted"
INCONCLUSIVE = "inconclusive"
DIRECTIONS = ("greater", "less")

# The metrics a finding may name; quadmimic.reports.verdicts computes each from stored runs.
FINDING_METRICS = (
    "train_survived",  # share of the training clips survived at the final checkpoint
    "train_tracked",  # share of the training clips tracked at the final checkpoint
    "failed_clips",  # training clips not survived at the final checkpoint (a count)
    "failed_clips_mean",  # the same, averaged over the evaluations during training
    "episode_reward",  # average episodic reward over the last 10 iterations
    "validation_survived",  # share of the held-out validation clips survived
    "star_completion",  # star-trace episode end / clip length at the finding's frictions
    "star_com_error",  # mean CoM error (m) on the star trace at the finding's frictions
    "jump_height_error",  # mean CoM-height error (m) on the jump clip at a checkpoint
    "transfer_gap",  # survived share on the other engine minus on the training engine
)


@dataclass(frozen=True)
class Finding:
    """One claim of the paper, as the number that decides it."""

    name: str
    """Short name: the verdict table's row (with the experiment's name)."""
    claim: str
    """The paper's claim in a few words."""
    metric: str
    """What is measured per seed (:data:`FINDING_METRICS`)."""
    variant: str
    """The experiment's variant the claim is about."""
    baseline: str | None = None
    """The variant it is compared with; None: ``variant`` against ``threshold`` alone."""
    direction: str = "greater"
    """The paper's side: ``greater`` (variant − baseline > threshold) or ``less``."""
    threshold: float = 0.0
    """The value the effect is compared with: 0 for a difference, a level for one variant."""
    checkpoint: float = 1.0
    """Fraction of the training budget whose evaluation is used (jump clip)."""
    frictions: tuple[float, ...] = ()
    """Frictions whose star-trace evaluations are averaged (star metrics)."""

    def __post_init__(self) -> None:
        require(
            self.metric in FINDING_METRICS,
            f"finding {self.name}: unknown metric "
            f"{self.metric!r} (known: {', '.join(FINDING_METRICS)})",
        )
        require(
            self.direction in DIRECTIONS,
            f"finding {self.name}: direction must be one of "
            f"{', '.join(DIRECTIONS)}, got {self.direction!r}",
        )
        require(math.isfinite(self.threshold), f"finding {self.name}: threshold must be finite")
        require(0.0 < self.checkpoint <= 1.0, f"finding {self.name}: checkpoint in (0, 1]")
        require(self.baseline != self.variant, f"finding {self.name}: variant is its baseline")
        object.__setattr__(self, "frictions", tuple(float(f) for f in self.frictions))
        require(all(f > 0 for f in self.frictions), f"finding {self.name}: frictions > 0")

    def expected(self) -> str:
        """The paper's side as a formula, e.g. ``ams − uniform < 0``."""
        lhs = self.variant if self.baseline is None else f"{self.variant} − {self.baseline}"
        return f"{lhs} {'>' if self.direction == 'greater' else '<'} {self.threshold:g}"


@dataclass(frozen=True)
class Effect:
    """The measured effect: mean, 95 % interval, seeds per side, the verdict and why."""

    mean: float
    low: float
    high: float
    seeds: tuple[int, ...]
    """Runs with a value, (variant,) or (variant, baseline): one per seed, and per engine
    where a variant trains on several."""
    verdict: str
    reason: str = ""
    """Why there is no interval, or that it has no width (zero variance); else empty."""

    @property
    def half_width(self) -> float:
        """Half the interval's width: the ``±`` of ``mean ± half``."""
        return (self.high - self.low) / 2


def _clean(values: Iterable[float | None]) -> np.ndarray:
    return np.asarray(
        [float(v) for v in values if v is not None and math.isfinite(float(v))], dtype=float
    )


def _betainc(a: float, b: float, x: float) -> float:
    """Regularised incomplete beta I_x(a, b) by its continued fraction (Numerical Recipes'
    ``betacf``, modified Lentz)."""
    if x <= 0.0 or x >= 1.0:
        return max(0.0, min(1.0, x))
    if x > (a + 1) / (a + b + 2):  # the fraction converges fast on this side only
        return 1.0 - _betainc(b, a, 1.0 - x)
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 400):
        for num in (
            m * (b - m) * x / ((a - 1 + 2 * m) * (a + 2 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 1 + 2 * m)),
        ):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            h *= c * d
        if abs(c * d - 1.0) < 1e-14:
            break
    log_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
    return math.exp(log_front + a * math.log(x) + b * math.log1p(-x)) * h / a


def t95(df: float) -> float:
    """Two-sided 95 % Student t quantile for ``df`` > 0 degrees of freedom, fractional ones
    included (Welch's): the t where P(|T| > t) = 0.05, by bisection on the exact tail
    I_{df/(df+t²)}(df/2, 1/2)."""
    require(df > 0 and math.isfinite(df), f"t quantile needs finite df > 0, got {df}")
    low, high = 0.0, 1e4
    for _ in range(200):
        mid = (low + high) / 2
        tail = _betainc(df / 2, 0.5, df / (df + mid * mid))
        low, high = (mid, high) if tail > 0.05 else (low, mid)
    return (low + high) / 2


def interval(
    values: Iterable[float | None], baseline: Iterable[float | None] | None = None
) -> tuple[float, float, float, tuple[int, ...]] | str:
    """(mean, low, high, seeds) of the mean (one sample) or of the difference of means
    (Welch); a string saying why there is none."""
    a = _clean(values)
    if baseline is None:
        if len(a) < 2:
            return f"fewer than 2 seeds with a value ({len(a)})"
        half = t95(len(a) - 1) * a.std(ddof=1) / math.sqrt(len(a))
        return float(a.mean()), a.mean() - half, a.mean() + half, (len(a),)
    b = _clean(baseline)
    if len(a) < 2 or len(b) < 2:
        return f"fewer than 2 seeds with a value ({len(a)} vs {len(b)})"
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    diff = float(a.mean() - b.mean())
    if va + vb == 0:  # every seed of both sides agrees: the interval is the point itself
        return diff, diff, diff, (len(a), len(b))
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    half = t95(df) * math.sqrt(va + vb)
    return diff, diff - half, diff + half, (len(a), len(b))


def decide(low: float, high: float, direction: str, threshold: float = 0.0) -> str:
    """The verdict of an interval [low, high] for a claim of ``direction`` past
    ``threshold``."""
    require(direction in DIRECTIONS, f"direction must be one of {', '.join(DIRECTIONS)}")
    above, below = low > threshold, high < threshold
    if not (above or below):
        return INCONCLUSIVE
    return REPRODUCED if above == (direction == "greater") else CONTRADICTED


def decide_finding(
    finding: Finding, values: Iterable[float | None], baseline: Iterable[float | None] = ()
) -> Effect:
    """The effect and verdict of ``finding`` from per-seed values of its variant (and of its
    baseline when it has one)."""
    result = interval(values, None if finding.baseline is None else baseline)
    if isinstance(result, str):
        return Effect(math.nan, math.nan, math.nan, (), INCONCLUSIVE, result)
    mean, low, high, seeds = result
    verdict = decide(low, high, finding.direction, finding.threshold)
    reason = ""
    if low == high:  # no spread: the point decides, and the reader is told so
        reason = "zero variance across seeds"
    return Effect(mean, low, high, seeds, verdict, reason)
