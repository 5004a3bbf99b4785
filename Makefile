# SLIDE-PM: `make demo` sets everything up and runs the default case; `make test` sets up and
# runs the tests. Both are idempotent and quick once set up.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.slidepm-setup

.PHONY: setup freefem plugins demo test test-slow clean

setup: freefem $(STAMP) plugins

freefem:
	@tools/install-freefem.sh

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

# the compiled kernels of freefem_scripts/plugins (ff-c++ from libfreefem++-dev); rebuilt when
# their source changes, and on a run's first use if this was skipped
plugins: freefem $(STAMP)
	@$(BIN)/python -c 'from orchestrator.freefem import build_plugins; build_plugins()'

demo: setup
	$(BIN)/slidepm run demo-scene
	$(BIN)/slidepm report runs/demo-scene

test: setup
	$(BIN)/python -m pytest -q

test-slow: setup
	$(BIN)/python -m pytest -q -m slow

clean:
	rm -rf runs .pytest_cache
