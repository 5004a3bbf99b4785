# SLIDE-PM: `make demo` sets everything up and runs the default case; `make test` sets up and
# runs the tests. Both are idempotent and quick once set up.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.slidepm-setup

.PHONY: setup freefem demo test test-slow clean

setup: freefem $(STAMP)

freefem:
	@tools/install-freefem.sh

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: setup
	$(BIN)/slidepm run demo-scene
	$(BIN)/slidepm report runs/demo-scene

test: setup
	$(BIN)/python -m pytest -q

test-slow: setup
	$(BIN)/python -m pytest -q -m slow

clean:
	rm -rf runs .pytest_cache
