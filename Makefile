# Two commands do all the set-up on a fresh machine with Python 3.11:
#   make demo   creates .venv if missing, installs roadsight, runs the whole pipeline
#   make test   creates .venv if missing, installs roadsight[dev], runs lint + the test suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
DEMO_ARGS ?= --budget small

.PHONY: demo test test-slow lint clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed-run: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@ $(VENV)/.installed-run

demo: $(VENV)/.installed-run
	$(BIN)/roadsight demo $(DEMO_ARGS)

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check src tests

test: lint
	$(BIN)/pytest

test-slow: lint
	$(BIN)/pytest -m "slow or not slow"

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache .hypothesis
