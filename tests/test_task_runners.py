"""pipeline/task_runners.py: how every flow here is run (its task runner, its temporary server)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from corract.runner import RunnerSpec
from corract.schema import ConfigError
from pipeline.task_runners import task_runner

REPO = Path(__file__).resolve().parents[1]
SETTING = "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS"

# Calls one of corract's flows with no PREFECT_API_URL; Prefect's temporary server is replaced by
# one that prints the startup timeout it was given and ends the process, so nothing runs.
PROBE = """
import os, sys, types
import prefect.server.api.server as server
from prefect.settings import PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS as STARTUP

def start(self, timeout=None):
    print("startup", timeout or STARTUP.value(), flush=True)
    os._exit(0)

server.SubprocessASGIServer.start = start
from corract.runner import RunnerSpec
if sys.argv[1] == "sweep":
    import pipeline.flows as flows
    flows.load_grid = lambda grid, project: types.SimpleNamespace(
        runner=RunnerSpec(), sweep_id="probe-000000", source=grid)
    flows.run_sweep("probe.yaml", ".")
else:
    from pipeline.evaluate_flow import evaluate_with_prefect
    evaluate_with_prefect(None, RunnerSpec())
sys.exit("the flow ran without starting a temporary server")
"""


@pytest.mark.parametrize(
    ("which", "user_value", "expected"),
    [("sweep", None, 120.0), ("evaluate", None, 120.0), ("sweep", "30", 30.0)],
)
def test_a_flows_temporary_server_gets_120_s_to_start_unless_the_user_says(
    which: str, user_value: str | None, expected: float, tmp_path: Path
) -> None:
    """Prefect's own 20 s ran out in a fresh clone; an exported value wins."""
    env = {k: v for k, v in os.environ.items() if k not in (SETTING, "PREFECT_API_URL")}
    env["PREFECT_HOME"] = str(tmp_path / "prefect")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    if user_value is not None:
        env[SETTING] = user_value
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, which],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    (line,) = [ln for ln in proc.stdout.splitlines() if ln.startswith("startup ")]
    assert float(line.split()[1]) == expected


def test_a_runner_without_its_package_is_a_clear_error() -> None:
    with pytest.raises(ConfigError, match="pip install prefect-ray"):
        task_runner(RunnerSpec("ray"))
