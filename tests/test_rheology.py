"""Eqs. 10-11 of the paper, by hand."""
import math

import pytest

from orchestrator.rheology import design_shear_rate, equivalent_viscosity, mean_pressure_of_layer


def test_flume_design_shear_rate_is_eq_10():
    # 1.80 m to the obstacle, 0.3 m mass length scale, arrival after 0.6 s: 1.8 / 0.18 = 10 1/s.
    assert design_shear_rate(1.80, 0.3, 0.6) == pytest.approx(10.0, rel=1e-12)


def test_equivalent_viscosity_is_eq_11_by_hand():
    # Table 1 dry sand: eta_B = 1 Pa s, phi = 41 deg, c = 0; p = 1000 Pa, gamma* = 10 1/s:
    # mu_N = 1000 * tan(41 deg) / 10 + 1 = 86.93 + 1 Pa s.
    cal = equivalent_viscosity(1.0, 41.0, 0.0, 1000.0, 10.0)
    assert cal.yield_stress == pytest.approx(869.2867, rel=1e-6)
    assert cal.equivalent_viscosity == pytest.approx(87.92867, rel=1e-6)


def test_wenjia_order_of_magnitude():
    # Table 2: eta_B = 136 Pa s, phi = 34 deg, c = 0.8 kPa, rho = 2100 kg/m3, arrival 100 s. A
    # 20 m thick flow (p = rho g h / 2) whose path is 2.5 mass lengths gives 5.6e6 Pa s, inside
    # the paper's 5.1e6 - 5.9e6 Pa s from Eq. 11.
    p = mean_pressure_of_layer(2100.0, 20.0)
    cal = equivalent_viscosity(136.0, 34.0, 800.0, p, design_shear_rate(2.5, 1.0, 100.0))
    assert 5.1e6 <= cal.equivalent_viscosity <= 5.9e6
    assert cal.equivalent_viscosity == pytest.approx(
        (p * math.tan(math.radians(34)) + 800) / 0.025 + 136, rel=1e-12)


def test_rejects_non_positive_inputs():
    with pytest.raises(ValueError):
        design_shear_rate(1.8, 0.3, 0.0)
