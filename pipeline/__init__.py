"""Orchestration over the library: the `corract` CLI, Prefect flows, MLflow tracking."""

import os as _os
from pathlib import Path as _Path

# Analytics and telemetry of DVC, MLflow and Prefect are off unless a user turns them on.
# Prefect's home is the working directory's .prefect/, like every path.
for _key, _value in {
    "DVC_NO_ANALYTICS": "1",
    "MLFLOW_DISABLE_TELEMETRY": "true",
    "DO_NOT_TRACK": "true",
    "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
    "PREFECT_HOME": str(_Path.cwd() / ".prefect"),
}.items():
    _os.environ.setdefault(_key, _value)
