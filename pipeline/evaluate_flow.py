"""Prefect flow `evaluate_episodes`: one evaluation's episodes fanned out as tasks, over any task
runner of `pipeline.task_runners.task_runner` (processes, a Dask cluster, Ray), the same rows as
`corract.evaluate.evaluate` in one process (`corract eval --runner ...`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from prefect import flow, task
from prefect.cache_policies import NO_CACHE

from corract.runner import RunnerSpec
from corract.schema import ConfigError
from pipeline.task_runners import run_flow


def episode_shards(spec: Any, size: int) -> list[tuple[int, Any]]:
    """`spec` cut into (offset, spec) shards of at most `size` episodes of one cell each.

    A shard's episode i is the whole evaluation's episode offset + i, so a shard keeps the
    traces and videos of the episodes the whole evaluation would keep (keep_traces, record).
    """
    if size < 1:
        raise ValueError("shard size must be at least 1")
    shards = []
    n = len(spec.seeds)
    for c, cell in enumerate(spec.cells):
        for j in range(0, n, size):
            seeds = tuple(spec.seeds[j : j + size])
            offset = c * n + j
            shards.append(
                (
                    offset,
                    dataclasses.replace(
                        spec,
                        cells=(cell,),
                        seeds=seeds,
                        keep_traces=min(max(spec.keep_traces - offset, 0), len(seeds)),
                        record=min(max(spec.record - offset, 0), len(seeds)),
                    ),
                )
            )
    return shards


@task(name="episodes", cache_policy=NO_CACHE)
def episodes_task(offset: int, shard: Any) -> list[dict[str, Any]]:
    """One shard's episodes in this worker (`corract.evaluate.evaluate`, one process)."""
    from corract import evaluate as ev

    results = ev.evaluate(shard, workers=1)
    for r in results:
        r["index"] += offset
    return results


@flow(name="corract-evaluate")
def evaluate_episodes(spec: Any, shard_size: int = 1) -> list[dict[str, Any]]:
    """Every episode of `spec` (a `corract.evaluate.EvalSpec`), one task per shard: the same
    list `corract.evaluate.evaluate(spec)` returns, in episode order."""
    futures = [
        episodes_task.submit(offset, shard) for offset, shard in episode_shards(spec, shard_size)
    ]
    results = [r for fut in futures for r in fut.result()]
    return sorted(results, key=lambda r: r["index"])


def evaluate_with_prefect(spec: Any, runner: RunnerSpec, shard_size: int = 1) -> list[dict]:
    """`corract.evaluate.evaluate(spec)` with the episodes spread by `runner` (processes, a Dask
    cluster, Ray). Threads share one process (the evaluation's worker state is per process):
    only with workers 1."""
    if runner.kind == "threads" and runner.workers > 1:
        raise ConfigError("evaluation episodes need process isolation: runner processes or dask")
    return run_flow(evaluate_episodes, runner, spec, shard_size)
