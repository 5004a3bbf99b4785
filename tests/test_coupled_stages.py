"""The hand-over from propagation to structure inside one case (cases/flume-65-wall): the wall
pressure averaged over the window of the windowed peak reaches the structure unchanged and is
scaled to the windowed peak force."""
from __future__ import annotations

import numpy as np
import pytest

from orchestrator import coupling
from orchestrator.case import load_case
from orchestrator.pipeline import run_case

from conftest import CASES


def test_propagation_pressure_loads_the_structure(tmp_path):
    case = load_case(CASES / "flume-65-wall" / "case.toml")
    summary = run_case(case, tmp_path, echo=lambda _: None, make_figures=False)
    prop = summary["stages"]["propagation"]["values"]
    struct = summary["stages"]["structure"]["values"]
    heights, pressures, _ = coupling.wall_pressure_at_peak(tmp_path / case.name / "propagation", 0.0)
    table_force = coupling.impact_table(heights, pressures)
    # Force preserved: the window-averaged table integrates to the windowed peak force of
    # stage 2 (the same average of its own integral of the wall pressure) ...
    assert table_force == pytest.approx(prop["peak_impact_force_windowed"], rel=0.02)
    # the intensity measures of the same profile: mean pressure x flow height is its force
    assert 0 < prop["wall_flow_height_windowed"] <= heights[-1] + 1e-9
    assert prop["wall_mean_pressure_windowed"] * prop["wall_flow_height_windowed"] == \
        pytest.approx(table_force, rel=0.02)
    # ... the structure applies the governing table (its quadrature on 0.01 m edges of a table
    # that ends abruptly where the contact ends costs < 2 %): the windowed peak's, or that of
    # the window of the largest moment when it is another window and the more demanding one
    # (decision 0005; which one governs here depends on the flow's last bits) ...
    governing = coupling.impact_table(struct["governing_load_pressure_height"],
                                      struct["governing_load_pressure"])
    assert struct["impact_force_ref"] == pytest.approx(governing, rel=0.02)
    if struct["governing_load"] == "windowed peak":
        assert governing == pytest.approx(table_force, rel=1e-6)
        # ... scaled so that the force at the demand is exactly stage 2's windowed peak
        assert struct["peak_force"] == pytest.approx(prop["peak_impact_force_windowed"],
                                                     rel=1e-12)
    else:
        assert struct["governing_load"] == "largest moment"
        cases = {c["name"]: c for c in struct["load_cases"]}
        assert set(cases) == {"windowed peak", "largest moment"}
        assert cases["largest moment"]["capacity_demand_ratio"] <= \
            cases["windowed peak"]["capacity_demand_ratio"]
        assert struct["peak_force"] == pytest.approx(governing, rel=0.02)
    assert struct["damage_class"] in (0, 1, 2)
    assert np.all(np.diff(heights) > 0)
