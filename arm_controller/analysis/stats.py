"""Small-sample statistics for the study: Student-t intervals of means and of paired differences.

No SciPy: the Student-t distribution function comes from the regularized incomplete
beta function (continued fraction, Numerical Recipes' ``betacf``), its quantile by
bisection. Accurate to ~1e-10, far below what a 20-seed study resolves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 300):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            break
    return h


def incomplete_beta(a: float, b: float, x: float) -> float:
    """Regularized incomplete beta I_x(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def t_cdf(t: float, df: float) -> float:
    """P(T <= t) for Student's t with ``df`` degrees of freedom."""
    tail = 0.5 * incomplete_beta(0.5 * df, 0.5, df / (df + t * t))
    return 1.0 - tail if t >= 0 else tail


@lru_cache(maxsize=256)
def t_quantile(p: float, df: float) -> float:
    """The p-quantile of Student's t (bisection on :func:`t_cdf`)."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must be in (0, 1), got {p!r}")
    lo, hi = -1e3, 1e3
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class Interval:
    """Mean of ``n`` values and its two-sided Student-t confidence interval."""

    mean: float
    low: float
    high: float
    n: int
    sd: float
    minimum: float
    maximum: float

    def contains(self, x: float) -> bool:
        """Whether ``x`` lies in [low, high]."""
        return self.low <= x <= self.high

    @property
    def excludes_zero(self) -> bool:
        """Whether the interval lies wholly on one side of 0 (a significant difference)."""
        return self.low > 0.0 or self.high < 0.0


def mean_interval(values: Sequence[float], level: float = 0.95) -> Interval:
    """Mean and the t-interval mean +- t_{(1+level)/2, n-1} sd / sqrt(n) (n = 1: no width)."""
    n = len(values)
    if n == 0:
        raise ValueError("no values")
    mean = math.fsum(values) / n
    if n == 1:
        return Interval(mean, mean, mean, 1, 0.0, values[0], values[0])
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1))
    half = t_quantile(0.5 + 0.5 * level, n - 1) * sd / math.sqrt(n)
    return Interval(mean, mean - half, mean + half, n, sd, min(values), max(values))


@dataclass(frozen=True)
class Paired:
    """a - b over paired samples (same seed): the interval of the mean difference, and how
    often a < b."""

    difference: Interval
    a_smaller: int
    n: int
    ratio: float  # mean(a) / mean(b)


def paired(a: Sequence[float], b: Sequence[float], level: float = 0.95) -> Paired:
    """a - b paired by index (seed): the t-interval of the mean difference at ``level``."""
    if len(a) != len(b) or not a:
        raise ValueError("paired samples need the same, non-zero length")
    diff = [x - y for x, y in zip(a, b, strict=True)]
    mean_b = math.fsum(b) / len(b)
    return Paired(
        mean_interval(diff, level), sum(1 for x, y in zip(a, b, strict=True) if x < y), len(a),
        (math.fsum(a) / len(a)) / mean_b if mean_b else math.inf,
    )
