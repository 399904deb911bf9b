# The two commands a new user needs: `make run` (the whole system) and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# `make run` installs only what the stack itself needs (no test or benchmark extras: no MAVProxy, vtk, OpenCV)
RUN_STAMP := $(VENV)/.installed-run
# extra launcher arguments, e.g. make run RUN_ARGS="--set sim.speedup=10"
RUN_ARGS ?=

.PHONY: venv run paper fly sim shore test lint typecheck docs bench clean

$(VENV)/bin/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip

$(RUN_STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/pip install -e .
	touch $(RUN_STAMP)

$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/pip install -e '.[test,bench,docs]'
	touch $(STAMP) $(RUN_STAMP)

venv: $(STAMP)

run: $(RUN_STAMP)
	$(BIN)/python -m stack $(RUN_ARGS)

paper: $(RUN_STAMP)
	$(BIN)/python -m autopilot paper --out out/paper

fly: $(RUN_STAMP)
	$(BIN)/python examples/fly_mission.py

sim: $(RUN_STAMP)
	$(BIN)/python -m sim --speedup 1

shore: $(RUN_STAMP)
	$(BIN)/python -m web --vehicle udpout:127.0.0.1:14550

lint: $(STAMP)
	$(BIN)/ruff check .

# mypy over the folders [tool.mypy] files lists in pyproject.toml (every package, tests, benchmarks, examples)
typecheck: $(STAMP)
	$(BIN)/mypy

# the reference manual, built from the docstrings into out/docs (mkdocs.yml; open out/docs/index.html), warnings
# as errors
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

test: $(STAMP) lint typecheck docs
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache .mypy_cache
