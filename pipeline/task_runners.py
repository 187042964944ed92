"""The Prefect task runner of a `corract.runner.RunnerSpec`, for every flow (the sweep's points,
pipeline/flows.py; an evaluation's episodes, pipeline/evaluate_flow.py).

Threads (default) or processes on this machine, `workers` tasks at a time; a Dask cluster
(prefect-dask): a scheduler's address, or without one a LocalCluster of `workers` processes on
127.0.0.1; Ray (prefect-ray, not installed here): a cluster's address. Its own module so that an
evaluation stage depends on it, not on the sweep flow.
"""

from __future__ import annotations

from typing import Any

from corract.runner import RunnerSpec
from corract.schema import ConfigError


def task_runner(spec: RunnerSpec) -> Any:
    """The Prefect task runner of a `RunnerSpec`."""
    if spec.kind == "threads":
        from prefect.task_runners import ThreadPoolTaskRunner

        return ThreadPoolTaskRunner(max_workers=spec.workers)
    if spec.kind == "processes":
        from prefect.task_runners import ProcessPoolTaskRunner

        return ProcessPoolTaskRunner(max_workers=spec.workers)
    if spec.kind == "dask":
        try:
            from prefect_dask import DaskTaskRunner
        except ImportError:
            raise ConfigError("runner dask needs prefect-dask: pip install prefect-dask") from None
        if spec.address:
            return DaskTaskRunner(address=spec.address)
        return DaskTaskRunner(
            cluster_class="distributed.LocalCluster",
            cluster_kwargs={
                "n_workers": spec.workers,
                "threads_per_worker": 1,
                "processes": True,
                "host": "127.0.0.1",
                "dashboard_address": None,
            },
        )
    if spec.kind == "ray":
        try:
            from prefect_ray import RayTaskRunner
        except ImportError:
            raise ConfigError("runner ray needs prefect-ray: pip install prefect-ray") from None
        return RayTaskRunner(address=spec.address) if spec.address else RayTaskRunner()
    raise ConfigError(f"unknown runner {spec.kind!r}")
