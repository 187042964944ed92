"""Intervals the report's verdicts rest on (95%, no scipy).

- `wilson_interval` (corract.metrics): a success rate.
- `newcombe_difference`: p1 - p2 of two independent rates, from their Wilson intervals (Newcombe
  1998, method 10, the "hybrid score" interval). It is narrower than asking whether the two Wilson
  intervals overlap (that test is conservative: two 95% intervals may overlap while the difference
  is significant).
- `mean_interval`: mean with a Student-t interval (t quantiles tabulated to df 30, beyond by the
  Cornish-Fisher expansion, within 1e-4 there).
- `ratio_interval`: the ratio of two positive means, by the delta method on the log scale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from corract.metrics import wilson_interval

Z95 = 1.959964
# two-sided 95% Student-t quantiles, df 1 .. 30
_T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179)
_T95 += (2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064)
_T95 += (2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t95(df: int) -> float:
    """Two-sided 95% Student-t quantile with `df` degrees of freedom."""
    if df < 1:
        return float("nan")
    if df <= len(_T95):
        return _T95[df - 1]
    z, n = Z95, df
    return (
        z
        + (z**3 + z) / (4 * n)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * n**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * n**3)
    )


@dataclass(frozen=True)
class Rate:
    k: int
    n: int

    @property
    def p(self) -> float:
        return self.k / self.n if self.n else float("nan")

    @property
    def ci(self) -> tuple[float, float]:
        return wilson_interval(self.k, self.n)

    def text(self) -> str:
        lo, hi = self.ci
        return f"{100 * self.p:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}] ({self.k}/{self.n})"


def newcombe_difference(a: Rate, b: Rate) -> tuple[float, float, float]:
    """(p_a - p_b, lower, upper): Newcombe's hybrid Wilson interval of the difference."""
    la, ua = a.ci
    lb, ub = b.ci
    d = a.p - b.p
    lo = d - math.sqrt((a.p - la) ** 2 + (ub - b.p) ** 2)
    hi = d + math.sqrt((ua - a.p) ** 2 + (b.p - lb) ** 2)
    return d, max(-1.0, lo), min(1.0, hi)


@dataclass(frozen=True)
class Mean:
    mean: float
    sem: float  # standard error (NaN with fewer than 2 values)
    n: int

    @property
    def ci(self) -> tuple[float, float]:
        if self.n < 2 or not math.isfinite(self.sem):
            return float("nan"), float("nan")
        h = t95(self.n - 1) * self.sem
        return self.mean - h, self.mean + h

    def text(self, fmt: str = ".3g") -> str:
        lo, hi = self.ci
        if not math.isfinite(lo):
            return f"{self.mean:{fmt}} (n={self.n})"
        return f"{self.mean:{fmt}} [{lo:{fmt}}, {hi:{fmt}}] (n={self.n})"


def mean_interval(values: np.ndarray | list[float]) -> Mean:
    """Mean and standard error of the finite values."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return Mean(float("nan"), float("nan"), 0)
    sem = float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) >= 2 else float("nan")
    return Mean(float(v.mean()), sem, len(v))


def ratio_interval(num: Mean, den: Mean) -> tuple[float, float, float]:
    """(num / den, lower, upper), 95% by the delta method on log(num) - log(den).

    NaN bounds when a mean is not positive or has no standard error (fewer than 2 values)."""
    if not (num.mean > 0 and den.mean > 0):
        return float("nan"), float("nan"), float("nan")
    r = num.mean / den.mean
    se = math.sqrt((num.sem / num.mean) ** 2 + (den.sem / den.mean) ** 2)
    if not math.isfinite(se):
        return r, float("nan"), float("nan")
    return r, r * math.exp(-Z95 * se), r * math.exp(Z95 * se)
