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

# Seconds Prefect's temporary server gets to start. Prefect's own 20 s ran out in a fresh clone
# (a new database, a cold disk: stop 43's first `corract sweep`); a later start took 22 s.
SERVER_STARTUP_S = 120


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


def run_flow(
    flow_: Any, spec: RunnerSpec, *args: Any, name: str | None = None, **kwargs: Any
) -> Any:
    """Call the Prefect flow `flow_(*args, **kwargs)` with `spec`'s task runner (and run name).

    Without PREFECT_API_URL Prefect starts a temporary server for the run, which gets
    SERVER_STARTUP_S to answer; a value the user set (PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_
    SECONDS, or a Prefect profile) wins: the setting is a default, not an override.
    """
    from prefect.settings import PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS as STARTUP
    from prefect.settings import temporary_settings

    options: dict[str, Any] = {"task_runner": task_runner(spec)}
    if name:
        options["flow_run_name"] = name
    with temporary_settings(set_defaults={STARTUP: SERVER_STARTUP_S}):
        return flow_.with_options(**options)(*args, **kwargs)
