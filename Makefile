# The two commands a new user needs: `make paper` (main job) and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv paper fly sim test lint typecheck docs bench clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install -e '.[test,bench,docs]'
	touch $(STAMP)

venv: $(STAMP)

paper: $(STAMP)
	$(BIN)/python -m autopilot paper --out out/paper

fly: $(STAMP)
	$(BIN)/python examples/fly_mission.py

sim: $(STAMP)
	$(BIN)/python -m sim --speedup 1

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
