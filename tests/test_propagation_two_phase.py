"""Two-phase mixture (propPhases = 2, paper Eqs. 1-8) against the one-phase solver.

With equal phase properties and equal initial velocities, phase p's equation is C_p times the
one-phase equation (the nodal line penalties are weighted by C_p too), so v_s = v_f = v solves
the mixture system and the run must reproduce the one-phase run. Remeshing is off here: the
bamg mesher amplifies 1e-16 round-off differences into different meshes (see
docs/propagation-solver.md), which is not a property of the two-phase model."""
from __future__ import annotations

import numpy as np
import pytest

from propagation_fixtures import read_csv, run_propagation, settling_box


def test_equal_phases_reproduce_the_one_phase_force_history(tmp_path):
    common = dict(t_end=0.3, propRemeshMode=0)
    one = run_propagation(tmp_path / "one", settling_box(**common))
    two = run_propagation(tmp_path / "two", settling_box(propPhases=2, propCs0=0.6, propDrag=1000.0,
                                                         **common))
    assert one["peak_impact_force"] > 1000.0          # a real dynamic load (hydrostatic 785 N/m)
    assert two["peak_impact_force"] == pytest.approx(one["peak_impact_force"], rel=0.01)
    f1, f2 = read_csv(tmp_path / "one" / "force.csv"), read_csv(tmp_path / "two" / "force.csv")
    assert len(f1["t_s"]) == len(f2["t_s"]) == one["steps"]
    assert np.allclose(f1["t_s"], f2["t_s"], rtol=0, atol=1e-9)
    # the whole history within 1 % of the peak (measured: identical to 12 digits)
    diff = np.abs(np.array(f1["force_N_per_m"]) - np.array(f2["force_N_per_m"]))
    assert diff.max() < 0.01 * one["peak_impact_force"]
    assert abs(two["mass_error"]) < 0.01
    # the phases did not separate: the final velocities of the two runs agree node by node
    n1, n2 = read_csv(tmp_path / "one" / "nodes_final.csv"), read_csv(tmp_path / "two" / "nodes_final.csv")
    assert np.allclose(n1["vx_m_per_s"], n2["vx_m_per_s"], atol=1e-6)
    assert np.allclose(n1["vy_m_per_s"], n2["vy_m_per_s"], atol=1e-6)


def test_drag_free_phases_with_different_density_do_separate(tmp_path):
    """A check that fails a solver which ignores phase f: a light, drag-free phase f does not
    follow the heavy phase s, so the mixture's wall force differs from the one-phase run."""
    common = dict(t_end=0.1, propRemeshMode=0)
    one = run_propagation(tmp_path / "one", settling_box(**common))
    two = run_propagation(tmp_path / "two", settling_box(propPhases=2, propCs0=0.6, propDrag=0.0,
                                                         propRhoF=500.0, **common))
    assert abs(two["peak_impact_force"] / one["peak_impact_force"] - 1) > 0.05
