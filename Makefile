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

test-pipeline: setup  # `make repro` of the whole smoke pipeline in a temporary copy (~5 min)
	$(VENV)/bin/pytest -q -m pipeline -n 0 tests/test_pipeline_smoke.py

# `make repro` runs the pipeline as a small make DAG, REPRO_JOBS jobs at a time (default 2: this
# machine's cores). First `dvc repro pairs bench limits`, with nothing beside it, so the latency
# the bench stage measures (and evaluate models) is an idle machine's. Then each policy's training,
# and its evaluations once its training is done, each one job: act and corract train together at
# one intra-op thread each, dp starts on the core act frees, and a policy's 7 evaluate stages
# start when its training ends and a job is free (evaluation workers always run at one thread).
# Last, `dvc repro` runs the report. Why: under stop 32's schedule (act and corract side by
# side, then every other stage in turn) a core would have idled for 19 min in stop 33 (act ended
# 19 min before corract, which runs at one thread), and no episode would run before dp had
# trained, though the evaluations are a third of the study. Stop 33's study took 121 min this
# way, stop 30's 159.5 min with every stage in turn. `make repro REPRO_JOBS=1` runs them in turn.
# DVC releases its repo lock while a stage's command runs (--wait-for-lock waits for the other
# process at the start and end of each), the MLflow database is created once beforehand, and
# each job runs with --single-item: its inputs are up to date by then, and a second process
# checking `pairs` while the first reads it fails on DVC's lock of that output
# (treeverse/dvc#5795). The training matrix of dvc.yaml, in the order the trainings start:
REPRO_POLICIES := act corract dp
REPRO_JOBS ?= 2

repro: setup
	$(VENV)/bin/dvc repro pairs bench limits
ifneq ($(strip $(REPRO_JOBS)),1)
	$(VENV)/bin/corract train init-tracking
	$(MAKE) --no-print-directory -j$(REPRO_JOBS) \
		$(addprefix repro-train-,$(REPRO_POLICIES)) $(addprefix repro-evaluate-,$(REPRO_POLICIES))
endif
	$(VENV)/bin/dvc repro

repro-train-%: setup
	OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $(VENV)/bin/dvc --wait-for-lock repro --single-item train@$*

# a policy left out of params' eval.policies has no evaluate stage: nothing to run
repro-evaluate-%: repro-train-%
	@if $(VENV)/bin/dvc stage list --name-only | grep -q '^evaluate@$*-'; then \
		echo "dvc repro --single-item --glob 'evaluate@$*-*'"; \
		$(VENV)/bin/dvc --wait-for-lock repro --single-item --glob 'evaluate@$*-*'; \
	fi

clean:
	rm -rf .pytest_cache .ruff_cache
