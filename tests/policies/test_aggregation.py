"""Temporal aggregation against a hand-computed example, both conventions; the action queue."""

from __future__ import annotations

import math

import pytest
import torch

from corract.compose import compose_params
from corract.config import InferenceConfig
from corract.policies import make_policy
from corract.policies.aggregation import TemporalAggregator, aggregation_weights


def _chunk(values: list[float]) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float32).view(1, -1, 1)  # (B=1, k, D=1)


# chunks predicted at steps 0..3 (k = 3); chunk s holds predictions for steps s, s+1, s+2
CHUNKS = [[1.0, 2.0, 3.0], [10.0, 20.0, 30.0], [100.0, 200.0, 300.0], [7.0, 8.0, 9.0]]


def _hand(step: int, convention: str, k: float) -> float:
    # predictions for `step`, newest first: chunk `step` entry 0, chunk step-1 entry 1, ...
    e = math.exp(-k)
    if step == 0:
        return 1.0
    if step == 1:  # newest 10 (chunk 1), oldest 2 (chunk 0)
        return (10 + e * 2) / (1 + e) if convention == "paper" else (2 + e * 10) / (1 + e)
    if step == 2:  # newest 100, then 20, oldest 3
        if convention == "paper":
            return (100 + e * 20 + e * e * 3) / (1 + e + e * e)
        return (3 + e * 20 + e * e * 100) / (1 + e + e * e)
    # step 3: chunk 0 no longer covers it: newest 7, then 200, oldest 30
    if convention == "paper":
        return (7 + e * 200 + e * e * 30) / (1 + e + e * e)
    return (30 + e * 200 + e * e * 7) / (1 + e + e * e)


@pytest.mark.parametrize("convention", ["paper", "act"])
def test_aggregation_equals_hand_computed(convention: str) -> None:
    k = 0.5
    agg = TemporalAggregator(3, k, convention)
    for step, chunk in enumerate(CHUNKS):
        out = agg(_chunk(chunk))
        assert out.shape == (1, 1)
        assert float(out) == pytest.approx(_hand(step, convention, k), rel=1e-6)
    agg.reset()
    assert float(agg(_chunk([5.0, 6.0, 7.0]))) == 5.0


def test_weights_order() -> None:
    w_paper, w_act = aggregation_weights(4, 0.1, "paper"), aggregation_weights(4, 0.1, "act")
    assert float(w_paper.sum()) == pytest.approx(1.0) and float(w_act.sum()) == pytest.approx(1.0)
    assert bool((w_paper[:-1] > w_paper[1:]).all())  # newest weighs most
    assert bool((w_act[:-1] < w_act[1:]).all())  # oldest weighs most
    with pytest.raises(ValueError, match="agg_convention"):
        aggregation_weights(2, 0.1, "other")


def _scripted(policy, chunks):
    it = iter(chunks)
    policy.predict_action_chunk = lambda obs: next(it)
    return policy


@pytest.mark.parametrize("convention", ["paper", "act"])
def test_select_action_aggregates(smoke_features, convention: str) -> None:
    f = smoke_features
    inf = InferenceConfig(temporal_agg=True, agg_k=0.5, agg_convention=convention)
    policy = make_policy("act", compose_params("smoke").policy_config("act"), f, None, inf)
    k = f.chunk_size
    chunks = [
        torch.arange(k, dtype=torch.float32).view(1, k, 1).expand(1, k, 7) * (s + 1)
        for s in range(3)
    ]
    _scripted(policy, chunks)
    outs = [policy.select_action({}) for _ in range(3)]
    e = math.exp(-0.5)
    # step 1: newest chunk 2 entry 0 = 0, oldest chunk 1 entry 1 = 1
    expect = (0 + e * 1) / (1 + e) if convention == "paper" else (1 + e * 0) / (1 + e)
    assert outs[1].shape == (1, 7)
    assert float(outs[1][0, 0]) == pytest.approx(expect)


def test_select_action_queue_without_aggregation(smoke_features) -> None:
    f = smoke_features
    inf = InferenceConfig(temporal_agg=False, n_action_steps=3)
    policy = make_policy("act", compose_params("smoke").policy_config("act"), f, None, inf)
    k = f.chunk_size
    chunks = [
        torch.arange(k, dtype=torch.float32).view(1, k, 1).expand(1, k, 7) + 100 * s
        for s in range(2)
    ]
    _scripted(policy, chunks)
    got = [float(policy.select_action({})[0, 0]) for _ in range(4)]
    assert got == [0.0, 1.0, 2.0, 100.0]
    policy.reset()
    with pytest.raises(StopIteration):
        policy.select_action({})  # the queue was cleared: a new chunk is requested
