"""Bingham to Newtonian: the equivalent viscosity of the paper's Eqs. 10-11.

A Bingham material (plastic viscosity mu_B, yield stress tau_c = p tan(phi) + c) is replaced by a
Newtonian fluid that matches it at a design point (gamma_dot*, tau*): mu_N = tau_c / gamma_dot*
+ mu_B. The design shear rate comes from the expected arrival time: the mass, of length scale
``mass_length``, travels ``path_length`` in ``arrival_time``, so
gamma_dot* = path_length / (mass_length * arrival_time)   (Eq. 10; 1.80 m / (0.3 m t) in the
flume). ``p`` is the mean pressure in a representative time step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Calibration:
    design_shear_rate: float  # gamma_dot* [1/s]
    yield_stress: float  # tau_c = p tan(phi) + c [Pa]
    mean_pressure: float  # p [Pa]
    equivalent_viscosity: float  # mu_N [Pa s]


def design_shear_rate(path_length: float, mass_length: float, arrival_time: float) -> float:
    """Eq. 10: gamma_dot* [1/s] from the travel path [m], the mass's length scale [m] and the
    expected arrival time [s]."""
    if min(path_length, mass_length, arrival_time) <= 0:
        raise ValueError("path_length, mass_length and arrival_time must be positive")
    return path_length / (mass_length * arrival_time)


def mean_pressure_of_layer(density: float, thickness: float, gravity: float = 9.81) -> float:
    """Mean lithostatic pressure [Pa] over a flowing layer of ``thickness`` [m]: rho g h / 2.
    A stand-in for the paper's 'mean pressure in a representative time step' before any run."""
    return 0.5 * density * gravity * thickness


def equivalent_viscosity(bingham_viscosity: float, friction_angle_deg: float, cohesion: float,
                         mean_pressure: float, shear_rate: float) -> Calibration:
    """Eq. 11: mu_N = (p tan(phi) + c) / gamma_dot* + mu_B, all SI (Pa s, deg, Pa, Pa, 1/s)."""
    if shear_rate <= 0:
        raise ValueError("the design shear rate must be positive")
    tau_c = mean_pressure * math.tan(math.radians(friction_angle_deg)) + cohesion
    return Calibration(shear_rate, tau_c, mean_pressure, tau_c / shear_rate + bingham_viscosity)
