"""Which Prefect task runner runs a flow's tasks (sweep points, evaluation episodes): a typed,
validated spec with no Prefect in it (pipeline/task_runners.py builds the runner).

Its own module so that an evaluation (`corract eval --runner ...`, a DVC stage's dependency)
depends on this spec only, not on the grid logic of corract/sweep.py: editing how grids are read
does not make DVC rerun every evaluation.
"""

from __future__ import annotations

import dataclasses
import os

from corract.schema import ConfigError

RUNNERS = ("threads", "processes", "dask", "ray")


@dataclasses.dataclass(frozen=True)
class RunnerSpec:
    """Which Prefect task runner runs the tasks (pipeline.task_runners.task_runner)."""

    kind: str = "threads"  # threads | processes | dask | ray
    workers: int = 1  # concurrent tasks (threads, processes, a local Dask cluster's workers)
    address: str | None = None  # a Dask scheduler (tcp://host:8786) or a Ray cluster (ray://...)

    def __post_init__(self) -> None:
        if self.kind not in RUNNERS:
            raise ConfigError(f"runner.kind: expected one of {RUNNERS}, got {self.kind!r}")
        if self.workers < 1:
            raise ConfigError(f"runner.workers: expected at least 1, got {self.workers}")
        if self.address is not None and self.kind not in ("dask", "ray"):
            raise ConfigError(f"runner.address: only for dask or ray, not {self.kind!r}")

    def point_threads(self, cpus: int | None = None) -> int | None:
        """Intra-op threads (OMP_NUM_THREADS) for each point when points share this machine.

        `workers` points at a time on `cpus` cores (default: this machine's) get cpus // workers
        threads each (at least 1), so concurrent trainings do not oversubscribe the cores. None,
        leaving torch's default, for one worker at a time or a remote cluster (its machines have
        their own cores).

        Whether sharing pays depends on the policy (2-core AMD EPYC, fp32): two corract trainings
        at 1 thread each ran at 27.1 and 27.3 samples/s, 54.4 together, against 36.8 for one on
        both cores (stop 28); two Diffusion Policy trainings at 1 thread each ran at 7.2 samples/s
        each, 14.4 together, against 22-27 for one on both cores (stop 42). So sweeps/seeds.yaml
        runs one point at a time.
        """
        local = self.kind in ("threads", "processes") or (self.kind == "dask" and not self.address)
        if not local or self.workers == 1:
            return None
        return max(1, (cpus or os.cpu_count() or 1) // self.workers)
