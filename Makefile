# roverpath — one command surface. `make help` lists the targets.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.DEFAULT_GOAL := help
.PHONY: help install run test lint format bench docs lock clean

help: ## List the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-8s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP) ## Create .venv and install roverpath with its development tools

run: $(STAMP) ## Start Redis, the API, a worker (and the viewer) with the demo loaded; Ctrl-C stops all
	$(PY) -m roverpath.devstack

test: $(STAMP) ## Run the whole test suite
	$(PY) -m pytest

lint: $(STAMP) ## ruff (lint + format check) over the code, mypy over backend/ and frontend/
	$(VENV)/bin/ruff check backend frontend tests bench $(wildcard docs/*.py)
	$(VENV)/bin/ruff format --check backend frontend tests bench $(wildcard docs/*.py)
	$(VENV)/bin/mypy

format: $(STAMP) ## Apply ruff's formatting and safe fixes
	$(VENV)/bin/ruff check --fix backend frontend tests bench $(wildcard docs/*.py)
	$(VENV)/bin/ruff format backend frontend tests bench $(wildcard docs/*.py)

bench: $(STAMP) ## Run the benchmarks in bench/ and print their figures
	$(PY) -m bench

docs: $(STAMP) ## Regenerate the figures in docs/ from the code
	$(PY) -m docs.make_figures

lock: ## Re-pin requirements/image.lock (what the Dockerfile installs) from a clean install
	rm -rf /tmp/roverpath-lock && $(PYTHON) -m venv /tmp/roverpath-lock
	/tmp/roverpath-lock/bin/pip install --quiet '.[server,viewer]'
	{ echo "# Every package of roverpath[server,viewer] (the Docker image), pinned from a clean install on"; \
	  echo "# Python 3.11 / linux x86_64: regenerate with make lock. The Dockerfile installs exactly these."; \
	  /tmp/roverpath-lock/bin/pip freeze --exclude roverpath; } > requirements/image.lock
	rm -rf /tmp/roverpath-lock

clean: ## Remove the virtualenv and caches
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
