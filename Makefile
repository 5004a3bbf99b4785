# SLIDE-PM: `make demo` sets everything up and runs the default case; `make test` sets up and
# runs the tests. Both are idempotent and quick once set up.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.slidepm-setup

.PHONY: setup freefem plugins demo test test-quick test-slow clean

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
	$(BIN)/python -m pytest -q -n auto --durations=15

# a loop of minutes while working: unit, validation and robustness tests, and one small case per
# stage (the default suite is `make test`)
QUICK := tests/test_case_validation.py tests/robustness tests/test_coupling.py tests/test_geometry.py \
	tests/test_meshing.py tests/test_docs.py tests/test_runner.py tests/test_rheology.py tests/test_api.py \
	tests/test_field_regression.py \
	tests/test_seepage.py::test_dupuit_discharge_rectangular_dam_within_3_percent \
	tests/test_slope_solver.py::test_infinite_slope_water_rise \
	tests/test_propagation_energy.py::test_collapsing_column_keeps_its_energy_and_its_front_speed \
	tests/test_structure_solver.py::test_elastic_cantilever_wall_timoshenko
test-quick: setup
	$(BIN)/python -m pytest -q -n auto $(QUICK)

test-slow: setup
	$(BIN)/python -m pytest -q -m slow

clean:
	rm -rf runs .pytest_cache
