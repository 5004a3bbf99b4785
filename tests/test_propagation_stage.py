"""Stage "propagation" through the case file: the 65 deg flume (paper Sect. 3)."""
from __future__ import annotations

import math

import pytest

from orchestrator.case import CaseError, load_case
from orchestrator.stages import propagation

from conftest import CASES
from propagation_fixtures import hydrostatic_deposit


def test_flume_65_hits_the_wall_and_settles_near_hydrostatic(tmp_path):
    case = load_case(CASES / "flume-65" / "case.toml")
    result = propagation.run(case, tmp_path / "propagation")
    fig = result.figures
    assert fig["checks"]["ok"], (fig["checks"], fig.get("stop_reason"))
    # Eq. 11 with the case's numbers, by hand: p tan(41 deg) / (1.8 / 0.3) + 1.
    p = case.section("propagation")["bingham"]["mean_pressure"]
    assert fig["equivalent_viscosity"] == pytest.approx(p * math.tan(math.radians(41)) / 6 + 1)
    assert abs(fig["mass_error"]) < 0.01 and fig["nodes_inside_max"] == 0
    assert 0.5 < fig["arrival_time"] < 2.0 and fig["peak_time"] >= fig["arrival_time"]
    hydro = hydrostatic_deposit(65.0, 0.3, fig["released_area"], 1379.0)
    assert fig["residual_force"] == pytest.approx(hydro, rel=0.15)
    assert fig["peak_impact_force_windowed"] > 3 * fig["residual_force"]


def test_propagation_input_is_checked(tmp_path):
    text = (CASES / "flume-65" / "case.toml").read_text()
    bad = text.replace("arrival_time = 1.0             # s\n", "")
    path = tmp_path / "case.toml"
    path.write_text(bad)
    with pytest.raises(CaseError) as info:
        load_case(path)
    assert "missing arrival_time" in str(info.value)
    path.write_text(text.replace("condition = \"frictional\"\nwall = true",
                                 "condition = \"frictional\"\nwall = true\nslip = 5.0"))
    with pytest.raises(CaseError) as info:
        load_case(path)
    assert "not slip" in str(info.value)


def test_wall_refinement_makes_the_mesh_finer_at_the_wall_only(tmp_path):
    """propagation.wall_mesh_size: the 45 deg flume on a 0.05 m mesh refined to 0.02 m at the
    impacted wall (growing back over 0.3 m), against the same run without refinement. At the
    end the deposit's nodes on the wall are about 0.02 m apart (0.05 m without), both runs pass
    their checks, and the force at rest moves towards the hydrostatic value of the deposit
    (51.5 N/m; measured 37.0 N/m uniform, 43.5 N/m refined; 50.8 N/m on a uniform 0.03 m mesh)."""
    import numpy as np

    base = ["propagation.mesh_size=0.05", "propagation.snapshots=0"]
    runs = {}
    for name, extra in (("uniform", []), ("refined", ["propagation.wall_mesh_size=0.02",
                                                      "propagation.wall_refine_distance=0.3"])):
        case = load_case(CASES / "flume-45" / "case.toml", base + extra)
        fig = propagation.run(case, tmp_path / name).figures
        assert fig["checks"]["ok"], (name, fig.get("warnings"))
        nodes = np.genfromtxt(tmp_path / name / "nodes_final.csv", delimiter=",", names=True)
        wall = np.sort(nodes["y"][np.abs(nodes["x"] - 0.3) < 1e-6])
        runs[name] = (fig, np.diff(wall))
    assert np.max(runs["refined"][1]) < 1.5 * 0.02 < np.min(runs["uniform"][1])
    hydrostatic = 51.5
    error = {name: abs(fig["residual_force"] - hydrostatic) for name, (fig, _) in runs.items()}
    assert error["refined"] < error["uniform"]
