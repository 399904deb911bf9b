# The two commands a new user needs: `make run` (the whole system) and `make test`.
#
# Every install comes from uv.lock (docs/dependencies.md): the same version of every direct and transitive
# dependency on every machine until someone re-locks on purpose with `make lock`. uv itself is pinned here and
# lives in its own small venv (.uv/), so syncing .venv exactly to the lock never removes the tool doing it.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
UV_VERSION := 0.13.15
UV_DIR := .uv
UV := $(UV_DIR)/bin/uv
# the interpreter is the machine's (never a downloaded one); the project venv is $(VENV)
export UV_PYTHON_DOWNLOADS := never
export UV_PROJECT_ENVIRONMENT := $(abspath $(VENV))
# Python keeps what it compiles (.pyc): with PYTHONDONTWRITEBYTECODE set (some machines set it) every process compiles
# pymavlink, FastAPI, SQLAlchemy ... again from source, and the tests start hundreds of processes; measured on
# tests/web/test_cli.py: 43.7 s of CPU without .pyc files, 20.8 s with them (docs/guide/dependencies.md#compiled-bytecode)
unexport PYTHONDONTWRITEBYTECODE
STAMP := $(VENV)/.installed
# `make run` installs only what the stack itself needs (no test or benchmark extras: no MAVProxy, vtk, OpenCV)
RUN_STAMP := $(VENV)/.installed-run
EXTRAS := --extra test --extra bench --extra docs
# extra launcher arguments, e.g. make run RUN_ARGS="--set sim.speedup=10"
RUN_ARGS ?=
# the suite on three workers (pytest-xdist) on two cores: it mostly waits on real time, so a third file at a time
# fills what the other two leave idle; the few real-time loops whose figures the tests judge (the companion, the
# simulator under it) start ahead of the other tests where allowed (tests/harness.py). A file per worker at a time
# (module fixtures start once); ports picked by the tests come from a slice of their own per worker
# (sim.process.pick_range); the files in collection order, the longest first (tests/conftest.py).
# PYTEST_ARGS= runs it serially.
PYTEST_ARGS ?= -n 3 --dist loadfile --no-loadscope-reorder
# the newest versions pyproject.toml allows, for `make test-latest`, and the oldest, for `make test-lowest`
LATEST := .venv-latest
LOWEST := .venv-lowest
# a fast subset of the suite: the pure libraries, the file readers, the API in-process, one flight through gcs
FAST_TESTS := tests/usvcore tests/autopilot tests/experiments/test_closed_loop.py tests/experiments/test_paper_scenario.py \
	tests/gcs/test_mission_files.py tests/gcs/test_mission_transfer.py tests/gcs/test_survey.py \
	tests/web/test_api_auth.py tests/web/test_api_missions.py tests/sim/test_config.py tests/test_cli_imports.py

.PHONY: venv run paper fly sim shore test suite lint typecheck docs bench lock test-latest test-lowest clean

$(UV):
	$(PY) -m venv $(UV_DIR)
	$(UV_DIR)/bin/pip install --quiet uv==$(UV_VERSION)

# --locked: refuse (and say so) when pyproject.toml changed without a re-lock; --inexact: keep the test extras
# when they are there already
$(RUN_STAMP): pyproject.toml uv.lock | $(UV)
	$(UV) sync --locked --inexact --python $(PY)
	touch $(RUN_STAMP)

$(STAMP): pyproject.toml uv.lock | $(UV)
	$(UV) sync --locked --python $(PY) $(EXTRAS)
	touch $(STAMP) $(RUN_STAMP)

venv: $(STAMP)

run: $(RUN_STAMP)
	$(BIN)/python -m stack $(RUN_ARGS)

paper: $(RUN_STAMP)
	$(BIN)/python -m experiments paper --out out/paper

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

# `make test` runs lint, the type check, the reference manual and the suite side by side: the suite mostly waits on
# real-time processes (on two cores it keeps about one busy), so the other three cost it no wall time, where before
# it they took about a minute. A failure in any of them fails `make test`; the suite still runs to its end.
ifeq ($(MAKECMDGOALS),test)
MAKEFLAGS += -j4
endif
test: lint typecheck docs suite

suite: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

bench: $(STAMP)
	$(BIN)/python -m benchmarks

# re-lock every dependency to the newest version pyproject.toml allows (then run make test and commit uv.lock)
lock: | $(UV)
	$(UV) lock --upgrade

# an early warning: a fresh venv with the newest allowed versions (not the lock), the packages that moved against
# the lock, then lint, typecheck and the fast tests with them. It may fail: the list above the failure says what moved.
test-latest: | $(UV)
	rm -rf $(LATEST)
	$(UV) venv --quiet --python $(PY) $(LATEST)
	VIRTUAL_ENV=$(abspath $(LATEST)) $(UV) pip install --quiet --upgrade -e '.[test,bench,docs]'
	$(UV) export --frozen --quiet --no-hashes --no-emit-project --no-header $(EXTRAS) -o $(LATEST)/locked.txt
	VIRTUAL_ENV=$(abspath $(LATEST)) $(UV) pip freeze > $(LATEST)/installed.txt
	$(LATEST)/bin/python tools/lock_drift.py $(LATEST)/locked.txt $(LATEST)/installed.txt
	$(LATEST)/bin/ruff check .
	$(LATEST)/bin/mypy
	$(LATEST)/bin/python -m pytest -q $(FAST_TESTS)

# the lower bounds in pyproject.toml are honest: every direct dependency at the oldest version it allows (their own
# dependencies as new as those allow), then the fast tests. Lint and typecheck are judged at the locked versions.
test-lowest: | $(UV)
	rm -rf $(LOWEST)
	$(UV) venv --quiet --python $(PY) $(LOWEST)
	VIRTUAL_ENV=$(abspath $(LOWEST)) $(UV) pip install --quiet --resolution lowest-direct -e '.[test,bench,docs]'
	$(LOWEST)/bin/python -m pytest -q $(FAST_TESTS)

clean:
	rm -rf $(VENV) $(LATEST) $(LOWEST) $(UV_DIR) out .pytest_cache .ruff_cache .mypy_cache
