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

# `make repro` trains the policies in SIDE_BY_SIDE at the same time, one intra-op thread each,
# then runs the rest of `dvc repro` (the other trainings at torch's default threads). On the
# 2-core AMD EPYC with AVX512_BF16 of stops 28-30, corract trained faster at one thread beside
# another training than alone at two (27 against 23 samples/s, results/hold-chase/ and stop 30's
# repro), so act and corract side by side cost about the slower one's time, not the sum.
# `make repro SIDE_BY_SIDE=` runs every stage in turn. DVC releases its repo lock while a stage's
# command runs (--wait-for-lock waits for the other process at the start and end of each), the
# MLflow database is created once beforehand, and each side stage runs with --single-item: its
# inputs are up to date by then, and a second process checking `pairs` while the first reads
# it fails on DVC's lock of that output (treeverse/dvc#5795).
SIDE_BY_SIDE ?= act corract

repro: setup
	$(VENV)/bin/dvc repro pairs
ifneq ($(strip $(SIDE_BY_SIDE)),)
	$(VENV)/bin/corract train init-tracking
	$(MAKE) --no-print-directory -j$(words $(SIDE_BY_SIDE)) $(addprefix side-train-,$(SIDE_BY_SIDE))
endif
	$(VENV)/bin/dvc repro

side-train-%: setup
	OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $(VENV)/bin/dvc --wait-for-lock repro --single-item train@$*

clean:
	rm -rf .pytest_cache .ruff_cache
