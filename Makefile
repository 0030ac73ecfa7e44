# softlanding: one local virtual environment, two entry points (see README Quick start).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= runs

# The lowest JAX release of the supported range (pyproject.toml); CI tests it too.
LOWEST_JAX ?= 0.7.0
VENV_LOW   ?= .venv-jax-lowest
STAMP_LOW  := $(VENV_LOW)/.installed

.PHONY: demo test test-docs test-lowest test-lowest-full lint bench clean install chromium

$(STAMP): pyproject.toml
	@echo "installing softlanding and its dependencies into $(VENV) (once; about a minute, quiet)..."
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,peers,rotorpy]'
	touch $(STAMP)

install: $(STAMP)

$(STAMP_LOW): pyproject.toml
	$(PYTHON) -m venv $(VENV_LOW)
	$(VENV_LOW)/bin/python -m pip install --quiet --upgrade pip
	$(VENV_LOW)/bin/python -m pip install --quiet -e '.[dev,peers]' 'jax==$(LOWEST_JAX)' 'jaxlib==$(LOWEST_JAX)'
	touch $(STAMP_LOW)

## Run the main job on its defaults: nominal lunar landing and nominal quadrotor landing.
demo: $(STAMP)
	MPLBACKEND=Agg $(BIN)/softlanding lunar --out $(OUT)/lunar
	MPLBACKEND=Agg $(BIN)/softlanding quadrotor --out $(OUT)/quadrotor

## The system Chromium for the report's browser tests (apt-get when missing; never a download).
chromium:
	bash .ci/chromium

## Install everything and run the test suite (what CI runs).
# The suite runs on PYTEST_WORKERS pytest-xdist processes (one test module per worker at a time,
# see tests/conftest.py); PYTEST_WORKERS=0 runs it in this process.
PYTEST_WORKERS ?= 2
test: $(STAMP) chromium
	@echo "lint, then the test suite: about 35 minutes on 2 cores (JAX compiles most of it), one dot per test"
	$(BIN)/ruff check src tests benchmarks examples
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup -m "not docs_run"

## Run every code block of README.md and docs/*.md (tests/test_docs_run.py; about 40 CPU-minutes
## of CLI runs, so not part of `make test`: run it before changing the docs).
test-docs: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup -m docs_run tests/test_docs_run.py

## The version-sensitive tests on the lowest supported JAX release (a second environment).
# CI's lowest-JAX job runs the tests that depend on the JAX version (runtime set-up, the
# G-MPSP Jacobian pass, the campaign hash, the batch-last interpreter of the quadrotor chunks,
# which reads jaxprs, the XLA CPU options, the core numerics), to keep
# CI near its 30-minute aim; `make test-lowest-full` runs the whole suite there (9-37 min on
# 2 cores, with and without warm compile caches; it passed on jax/jaxlib 0.7.0 at 5c93d91,
# 2026-12-18: 588 passed, 1 skipped (RotorPy, not in that environment), 629 s).
LOWEST_TESTS ?= tests/core tests/gmpsp/test_jacobian_pass.py tests/gmpsp/test_constrained.py \
	tests/montecarlo/test_campaign_hash.py \
	tests/montecarlo/test_batch_layout.py
test-lowest: $(STAMP_LOW)
	MPLBACKEND=Agg $(VENV_LOW)/bin/python -m pytest -q $(LOWEST_TESTS)

## The whole suite on the lowest supported JAX release (not part of CI for its length).
test-lowest-full: $(STAMP_LOW) chromium
	MPLBACKEND=Agg $(VENV_LOW)/bin/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup -m "not docs_run"

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) $(VENV_LOW) $(OUT) .pytest_cache .ruff_cache
