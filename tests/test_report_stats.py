"""The report's statistics and verdict rules on known values (no eval folders needed)."""

from __future__ import annotations

import math

import numpy as np

from corract.report.claims import (
    INCONCLUSIVE,
    NOT_REPRODUCED,
    REPRODUCES,
    compare_rates,
    missing_text,
)
from corract.report.stats import Rate, mean_interval, newcombe_difference, ratio_interval, t95

MAIN = ("standard", "low_light", "camera_occlusion", "target_occlusion", "target_maneuver")


def test_intervals_match_known_values():
    lo, hi = Rate(18, 20).ci
    assert (round(lo, 4), round(hi, 4)) == (0.6990, 0.9721)
    # Newcombe (1998) table II example: 56/70 vs 48/80 -> 0.2 [0.0524, 0.3339]
    d, lo, hi = newcombe_difference(Rate(56, 70), Rate(48, 80))
    assert (round(d, 4), round(lo, 4), round(hi, 4)) == (0.2, 0.0524, 0.3339)
    assert (t95(2), t95(19)) == (4.303, 2.093)
    assert abs(t95(31) - 2.0395) < 1e-4 and abs(t95(60) - 2.0003) < 1e-4
    m = mean_interval([1.0, 2.0, 3.0, np.nan])
    assert m.n == 3 and m.mean == 2.0 and abs(m.ci[1] - (2 + 4.303 / math.sqrt(3))) < 1e-9
    r, lo, hi = ratio_interval(mean_interval([2.0, 2.2, 1.8]), mean_interval([1.0, 1.1, 0.9]))
    assert abs(r - 2.0) < 1e-12 and lo < 2.0 < hi
    assert math.isnan(ratio_interval(mean_interval([1.0]), mean_interval([1.0, 2.0]))[1])


def test_rate_comparison_verdicts():
    assert compare_rates("x", Rate(18, 20), Rate(6, 20)).status == REPRODUCES
    assert compare_rates("x", Rate(4, 20), Rate(16, 20)).status == NOT_REPRODUCED
    p = compare_rates("x", Rate(10, 20), Rate(9, 20))
    assert (p.status, p.reason) == (INCONCLUSIVE, "intervals overlap")


def test_missing_text_groups_by_policy():
    items = [f"corract on {s}" for s in MAIN] + ["dp on standard", "dp on grayscale"]
    assert missing_text(items) == "corract on all five main scenarios; dp on standard, grayscale"
