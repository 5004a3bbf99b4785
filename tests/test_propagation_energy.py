"""The propagation stage's energy budget (result.json "energy", energy.csv) and the flow it
measures: the budget closes, and a fast low-viscosity flow (the collapse of a liquid column,
Martin & Moyce 1952) keeps its energy, so that its front converges under refinement and does not
depend on the viscosity. Reference values: docs/propagation-solver.md, "Energy budget" and
"Collapsing column"."""
from __future__ import annotations

import pytest

from propagation_fixtures import (collapsing_column, column_front, energy_history,
                                  run_propagation, settling_box, sliding_block)

TERMS = ("viscous_dissipation", "drag_dissipation", "boundary_work", "correction_work",
         "numerical_dissipation", "time_stepping_dissipation", "residual")

#: Front of the column (Z = x / width) at T = t sqrt(2 g / width) = 2 and 3 on the finest mesh of
#: the slow mesh study below (width 0.5 m, h 0.0125 m, mu 0.01 Pa s): 2.685 and 4.136.
CONVERGED_FRONT = {2.0: 2.685, 3.0: 4.136}


def _closes(energy: dict) -> float:
    """What the terms leave unexplained of the released potential energy, relative to it."""
    released = energy["potential_released"]
    explained = energy["kinetic"] - energy["kinetic_initial"] + sum(energy[k] for k in TERMS[:-1])
    return (released - explained) / released


def test_budget_of_a_settling_column_closes_and_goes_into_viscous_shear(tmp_path):
    """A viscous column (200 Pa s) slumps in a closed box and comes to rest: the potential
    energy it releases goes into viscous dissipation, and the budget closes: the residual (what
    the solve's own energy identity does not explain of the change of kinetic plus potential
    energy over each step) is within 1 % of the released energy."""
    res = run_propagation(tmp_path / "box", settling_box(t_end=2.0), timeout=240)
    e = res["energy"]
    assert e["unit"] == "J/m"
    assert e["potential_released"] > 0
    assert _closes(e) == pytest.approx(e["residual"] / e["potential_released"], abs=1e-9)
    assert abs(e["residual"]) < 0.01 * e["potential_released"]
    assert e["kinetic"] < 0.01 * e["potential_released"]           # at rest
    assert e["viscous_dissipation"] > 0.8 * e["potential_released"]
    # the history ends where result.json does
    hist = energy_history(tmp_path / "box")
    assert hist["kinetic_J_per_m"][-1] == pytest.approx(e["kinetic"], rel=1e-6)
    assert hist["residual_J_per_m"][-1] == pytest.approx(e["residual"], rel=1e-6, abs=1e-9)


def test_budget_of_a_block_sliding_on_a_slip_bed_closes_and_goes_into_the_bed(tmp_path):
    """A stiff viscous block (2000 Pa s) on a 20 deg Navier slip bed (2000 Pa s/m) slides down
    nearly as a plug: most of its energy goes into the bed (boundary work), and the budget
    closes within 1 %. The residual compares the measured change of kinetic plus potential
    energy with what the solve reports it dissipated: a wrong slip or penalty term would show
    there."""
    res = run_propagation(tmp_path / "slide", sliding_block(mu=2000.0, slip=2000.0), timeout=240)
    e = res["energy"]
    assert res["checks"]["ok"]
    assert abs(e["residual"]) < 0.01 * e["potential_released"]
    assert e["boundary_work"] > 0.8 * e["potential_released"]
    assert 0 < e["viscous_dissipation"] < 0.2 * e["potential_released"]
    assert abs(e["numerical_dissipation"]) < 0.01 * e["potential_released"]


def test_collapsing_column_keeps_its_energy_and_its_front_speed(tmp_path):
    """The column (width 0.5 m, water-like 0.01 Pa s, coarse 0.1 m mesh) on a frictionless
    floor: by T = 3 it has turned 97 % of the released potential energy into kinetic energy
    (remeshing and transfer take under 2 %, the backward-Euler steps under 5 %), and its front is
    within 3 % of the converged position. Dropping the bubble every step (carry_bubble = false)
    lost more than half of the energy and put the front 25 % behind."""
    width = 0.5
    res = run_propagation(tmp_path / "col", collapsing_column(width=width, h=0.1, end_T=3.0,
                                                             propCarryBubble=True),
                          timeout=240)
    e = res["energy"]
    released = e["potential_released"]
    assert res["checks"]["ok"]
    assert abs(e["residual"]) < 0.01 * released
    assert e["kinetic"] > 0.9 * released
    assert abs(e["numerical_dissipation"]) < 0.02 * released
    assert e["time_stepping_dissipation"] < 0.05 * released
    z2, z3 = column_front(tmp_path / "col", width, (2.0, 3.0))
    assert z2 == pytest.approx(CONVERGED_FRONT[2.0], rel=0.03)
    assert z3 == pytest.approx(CONVERGED_FRONT[3.0], rel=0.03)


@pytest.mark.slow
def test_collapsing_column_converges_under_refinement_and_not_with_viscosity(tmp_path):
    """The column on three meshes (h = 0.05, 0.025, 0.0125 m, width 0.5 m) at 0.01 Pa s and on
    two at 0.001 Pa s: numerical dissipation under 5 % of the released energy up to T = 3.5 (the
    front has run more than three widths), the front at T = 2 and 3 moves less than 3 % between
    the two finest meshes, monotonically, and 0.001 and 0.01 Pa s agree within 3 %."""
    width = 0.5
    fronts = {}
    for mu, sizes in ((0.01, (0.05, 0.025, 0.0125)), (0.001, (0.05, 0.025))):
        for h in sizes:
            folder = tmp_path / f"mu{mu}-h{h}"
            res = run_propagation(folder, collapsing_column(width=width, h=h, mu=mu, end_T=3.5,
                                                     propCarryBubble=True),
                                  timeout=3000)
            e = res["energy"]
            assert res["checks"]["ok"], (mu, h)
            assert abs(e["residual"]) < 0.01 * e["potential_released"], (mu, h)
            assert e["numerical_dissipation"] < 0.05 * e["potential_released"], (mu, h)
            fronts[mu, h] = column_front(folder, width, (2.0, 3.0))
    for k in range(2):
        coarse, medium, fine = (fronts[0.01, h][k] for h in (0.05, 0.025, 0.0125))
        assert abs(fine - medium) < 0.03 * fine
        assert abs(fine - medium) <= abs(medium - coarse) + 1e-3 * fine     # monotone approach
        assert fronts[0.001, 0.025][k] == pytest.approx(fronts[0.01, 0.025][k], rel=0.03)
