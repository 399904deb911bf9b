# The two commands a new user needs: `make run` (the whole system) and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# `make run` installs only what the stack itself needs (no test or benchmark extras: no MAVProxy, vtk, OpenCV)
RUN_STAMP := $(VENV)/.installed-run
# extra launcher arguments, e.g. make run RUN_ARGS="--set sim.speedup=10"
RUN_ARGS ?=

.PHONY: venv paper fly sim test lint bench clean

$(VENV)/bin/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip

$(RUN_STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/pip install -e .
	touch $(RUN_STAMP)

$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/pip install -e '.[test,bench]'
	touch $(STAMP) $(RUN_STAMP)

venv: $(STAMP)

.PHONY: run
run: $(RUN_STAMP)
	$(BIN)/python -m stack $(RUN_ARGS)

paper: $(STAMP)
	$(BIN)/python -m autopilot paper --out out/paper

fly: $(STAMP)
	$(BIN)/python examples/fly_mission.py

sim: $(STAMP)
	$(BIN)/python -m sim --speedup 1

lint: $(STAMP)
	$(BIN)/ruff check .

test: $(STAMP) lint
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache
