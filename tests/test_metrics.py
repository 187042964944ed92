"""Wilson intervals and trajectory-cluster divergence on hand-computed examples."""

from __future__ import annotations

import numpy as np
import pytest

from corract.metrics import cluster_divergence, tool_points, wilson_interval


def test_wilson_interval_known_values():
    # 8 of 10: the textbook 95% Wilson interval is (0.490, 0.943)
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_identical_chunks_have_no_divergence():
    chunk = np.linspace(0, 1, 10)[:, None] * np.ones((1, 6))  # (10, 6)
    # a policy that predicts the same absolute trajectory every step
    chunks = [(t, chunk[t : t + 5]) for t in range(5)]
    mean, per_step = cluster_divergence(chunks)
    assert mean == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(per_step[0])  # only one chunk predicts step 0


def test_divergence_matches_a_hand_example():
    # two chunks in 1-D: step 1 gets predictions 1 and 3 (mean 2, distances 1, 1 -> 1);
    # step 2 gets 2 and 5 (mean 3.5 -> 1.5); steps 0 and 3 have one prediction each.
    chunks = [(0, np.array([[0.0], [1.0], [2.0]])), (1, np.array([[3.0], [5.0], [9.0]]))]
    mean, per_step = cluster_divergence(chunks)
    np.testing.assert_allclose(per_step[1:3], [1.0, 1.5])
    assert np.isnan(per_step[0]) and np.isnan(per_step[3])
    assert mean == pytest.approx(1.25)
    # three points at one step: 0, 0, 3 -> mean 1, distances 1, 1, 2 -> 4/3
    chunks = [(0, np.array([[0.0]])), (0, np.array([[0.0]])), (0, np.array([[3.0]]))]
    assert cluster_divergence(chunks)[0] == pytest.approx(4 / 3)


def test_tool_points_follow_the_bench_kinematics():
    from sim.piper import forward_kinematics
    from sim.platform import HOME_Q, TOOL_FROM_FLANGE

    pts = tool_points(np.stack([HOME_Q, HOME_Q + 0.1]))
    np.testing.assert_allclose(pts[0], (forward_kinematics(HOME_Q)[-1] @ TOOL_FROM_FLANGE)[:3, 3])
    assert pts.shape == (2, 3) and not np.allclose(pts[0], pts[1])
