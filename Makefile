# `make run` and `make test` are the two commands a new user needs; both set up .venv first.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
REPO := $(CURDIR)
include hermetic.env
export $(shell sed -n 's/^\([A-Z_][A-Z0-9_]*\)=.*/\1/p' hermetic.env)
VENV := $(REPO)/.venv
export PATH := $(VENV)/bin:$(PATH)
INSTALLED := $(VENV)/.installed

.PHONY: setup run run-paper test test-fast flow ui-prefect ui-mlflow bench clean constraints deps

setup: $(INSTALLED)

$(INSTALLED): pyproject.toml tools/bootstrap.sh tools/constraints.txt hermetic.env
	bash tools/bootstrap.sh
	touch $@

run: $(INSTALLED)
	dvc repro

run-paper: $(INSTALLED)  # the paper's full sizes (profiles/paper.yaml) as a DVC experiment; GPU
	dvc exp run $$(python -m flows.cli profile paper)

# Test files are shared out whole between this many processes (pytest-xdist): the end-to-end
# file, about half the suite's time, on one, the rest on the other. 0: one process.
TEST_WORKERS ?= 2

test: $(INSTALLED)
	python -m pytest -n $(TEST_WORKERS) --dist loadfile

test-fast: $(INSTALLED)
	python -m pytest -n $(TEST_WORKERS) --dist loadfile -m "not slow"

flow: $(INSTALLED)
	python -m flows.pipeline

# `make ui-prefect PORT=4300`: the Prefect server on that port (default 4200) with its UI asking
# that port's API (with `--port` alone the UI follows PREFECT_API_URL, or else asks port 4200).
# It prints the UI's address and the PREFECT_API_URL that sends flows there.
ui-prefect: PREFECT_PORT = $(if $(filter command line,$(origin PORT)),$(PORT),4200)
ui-prefect: $(INSTALLED)
	@echo "Prefect UI: http://127.0.0.1:$(PREFECT_PORT) (flows report to it with" \
	    "PREFECT_API_URL=http://127.0.0.1:$(PREFECT_PORT)/api)"
	PREFECT_SERVER_API_HOST=127.0.0.1 PREFECT_SERVER_API_PORT=$(PREFECT_PORT) \
	    PREFECT_API_URL=http://127.0.0.1:$(PREFECT_PORT)/api \
	    PREFECT_UI_API_URL=http://127.0.0.1:$(PREFECT_PORT)/api \
	    prefect server start --host 127.0.0.1 --port $(PREFECT_PORT)

# `make ui-mlflow PORT=5001`: MLflow's UI on MLFLOW_WORKERS uvicorn workers (MLflow starts 4,
# which took two minutes to answer on two busy cores) and without its job runner (GenAI scorers
# and issue detection: nothing here uses them). It prints the address that opens the runs table
# with the headline metrics (adapters/tracking.py: MLflow 3.18 opens the GenAI traces page
# without it). PORT counts from the command line only: ui-prefect reads it with its own default.
MLFLOW_WORKERS ?= 1
ui-mlflow: MLFLOW_PORT = $(if $(filter command line,$(origin PORT)),$(PORT),5000)
ui-mlflow: $(INSTALLED)
	@echo "MLflow runs table: $$(python -m adapters.tracking $(MLFLOW_PORT))"
	MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false mlflow ui --host 127.0.0.1 --port $(MLFLOW_PORT) \
	    --workers $(MLFLOW_WORKERS) --backend-store-uri "$(MLFLOW_TRACKING_URI)" \
	    --default-artifact-root "$(PASTURE_MLFLOW_ARTIFACT_ROOT)"

# Pin every installed package (after changing pyproject.toml): the header stays, the rest is
# what .venv holds now, less pip, uv and torch (pinned in pyproject.toml, a local CPU wheel).
constraints: $(INSTALLED)
	{ sed -n '/^#/p' tools/constraints.txt; uv pip freeze --python $(VENV)/bin/python \
	    --exclude-editable | grep -vE '^(pip|uv|torch)=='; } > tools/constraints.txt.new
	mv tools/constraints.txt.new tools/constraints.txt

# Rewrite each dvc.yaml stage's code deps from its imports (after adding or moving a module).
deps: $(INSTALLED)
	python tools/dvc_deps.py

bench: $(INSTALLED)
	for script in bench/*.py; do python "$$script"; done

clean:
	rm -rf .state mlflow.db mlruns/* data/interim data/processed data/models data/gp metrics/*.json metrics/*.md metrics/train metrics/headline plots/*
