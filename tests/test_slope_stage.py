"""Stage "slope" through the case file: the demo slope fails under the rising water table and
its triggered mass is the clipped hull of the displacement jump."""
from __future__ import annotations

import pytest
from shapely.geometry import Polygon

from orchestrator.case import load_case, slope_outline
from orchestrator.stages import slope

from conftest import CASES


@pytest.fixture(scope="module")
def demo_slope(tmp_path_factory):
    case = load_case(CASES / "demo" / "case.toml")
    return case, slope.run(case, tmp_path_factory.mktemp("slope") / "slope")


def test_demo_slope_fails_under_rising_water(demo_slope):
    case, result = demo_slope
    fig = result.figures
    assert fig["analysis_mode"] == "water_rise" and fig["initial_stress"]
    assert fig["initial_state_converged"] and fig["failed"]
    # The bracket is tighter than the tolerance and lies between the start depth and the surface.
    lo, hi = fig["critical_water_depth_diverged"], fig["critical_water_depth_converged"]
    assert 0 <= lo < hi <= case.section("seepage")["table_depth"]
    assert hi - lo <= case.section("slope")["water_rise_tolerance"] + 1e-9


def test_triggered_mass_lies_in_the_cover_and_shrinks_with_the_threshold(demo_slope):
    case, result = demo_slope
    fig = result.figures
    mass = Polygon(fig["triggered_polygon"])
    cover = Polygon(case.section("slope")["layers"][1]["polygon"])
    assert fig["triggered_area"] == pytest.approx(mass.area, rel=1e-9)
    assert mass.intersection(cover).area > 0.95 * mass.area
    assert mass.within(slope_outline(case.data).buffer(1e-6))
    areas = [fig["area_sensitivity"][k] for k in sorted(fig["area_sensitivity"], key=float)]
    assert all(a >= b for a, b in zip(areas, areas[1:]))
    # Bounded above by the ground surface and below by a failure surface.
    assert fig["ground_surface_part"] and fig["failure_surface"]
