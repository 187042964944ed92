# Everything runs inside .venv at the repository root. torch is installed first as the CPU build.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.corract-installed
export DVC_NO_ANALYTICS := 1
export MLFLOW_DISABLE_TELEMETRY := true
export DO_NOT_TRACK := true
export PREFECT_SERVER_ANALYTICS_ENABLED := false
export PREFECT_HOME := $(CURDIR)/.prefect
# DVC stages call `corract ...`: the venv's bin comes first on PATH
export PATH := $(CURDIR)/$(VENV)/bin:$(PATH)

.PHONY: setup test test-pipeline lint format repro clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[test]"
	@$(PY) -c "import torch, sys; sys.exit('CUDA build of torch installed' if torch.version.cuda else 0)"
	@touch $(STAMP)

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: setup
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

test: setup lint
	$(VENV)/bin/pytest -q

test-pipeline: setup  # `dvc repro` of the whole smoke pipeline in a temporary copy (~5 min)
	$(VENV)/bin/pytest -q -m pipeline -n 0 tests/test_pipeline_smoke.py

repro: setup
	$(VENV)/bin/dvc repro

clean:
	rm -rf .pytest_cache .ruff_cache
