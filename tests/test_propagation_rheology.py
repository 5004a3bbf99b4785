"""Viscoplastic rheology and Coulomb friction of the flow stage (lib/propagation_rheology.idp,
lib/propagation_coulomb.idp) against closed forms (../shared/reference/README.md, "Yield-stress
flow and friction"): steady Stokes solves (propSteady) of a Bingham layer on a no-slip 30 deg
incline, and a rigid (Bingham) block released on a Coulomb incline."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from propagation_fixtures import (FRICTIONLESS, deposit_height_ratios, energy_history,
                                  film_in_slope_frame, film_on_incline, read_csv,
                                  run_propagation, set_lines, settling_box, sliding_block)

G, RHO, ALPHA, DEPTH, MU_B = 9.81, 1000.0, 30.0, 0.1, 10.0
DRIVE = RHO * G * math.sin(math.radians(ALPHA))      # Pa/m, the along-slope weight per volume


def bingham_film(folder, yield_stress, regularisation_time, length=4.0, h=0.01):
    params = film_on_incline(alpha_deg=ALPHA, depth=DEPTH, length=length, h=h, mu=MU_B, rho=RHO,
                             propRheology=1, propYieldStress=yield_stress,
                             propConsistency=MU_B, propRegTime=regularisation_time,
                             propPicardTol=1e-3, propPicardMax=150)
    result = run_propagation(folder, params)
    s, d, u, un = film_in_slope_frame(folder, ALPHA)
    return result, s, d, u, un


def plug_profile(d, yield_stress):
    """Along-slope velocity [m/s] of the ideal Bingham layer at depth coordinate d above the bed:
    sheared below h0 = h - tau_y / (rho g sin a), the plug above it."""
    h0 = DEPTH - yield_stress / DRIVE
    y = np.minimum(d, h0)
    return DRIVE * (h0 * y - y**2 / 2) / MU_B, DRIVE * h0**2 / (2 * MU_B)


def test_bingham_layer_flows_as_a_plug_over_a_sheared_layer(tmp_path):
    """tau_y = half the bed stress: the plug (top half) moves at rho g sin(a) h0^2 / (2 mu_B),
    the sheared half follows the half-parabola. Measured (h 0.01 m, m 30 s, 4 m long layer):
    surface +1.0 %, profile within 1.9 % of the plug speed; the closed form of the regularised
    law itself is +0.27 % at m = 30 s. A 2 m layer is 3.1 % fast: the rigid plug carries the
    stress of the layer's free ends far along it. A Newtonian fluid of viscosity mu_B would
    move 4 times as fast; a yield stress off by 10 % moves the plug speed by 21 %."""
    tau = 0.5 * DRIVE * DEPTH
    result, s, d, u, un = bingham_film(tmp_path / "plug", tau, 30.0)
    assert result["steady"]
    rheo = result["rheology"]
    assert rheo["model"] == "bingham" and rheo["picard_capped_solves"] == 0
    # Newton: Picard alone stalls at a misfit of about 0.1 here and would take the 150 allowed
    assert rheo["picard_iterations_max"] <= 40
    centre = np.abs(s) < 0.3
    profile, plug_speed = plug_profile(d[centre], tau)
    top = centre & (d > DEPTH - 1e-6)
    assert top.sum() >= 5
    assert u[top].mean() == pytest.approx(plug_speed, rel=0.03)
    assert np.max(np.abs(u[centre] - profile)) < 0.04 * plug_speed
    plug = centre & (d > DEPTH - 0.5 * tau / DRIVE)     # the upper half of the plug: rigid
    assert np.ptp(u[plug]) < 0.02 * plug_speed
    assert np.max(np.abs(un[centre])) < 0.01 * plug_speed


def test_a_two_phase_mixture_yields_at_the_solid_share_of_the_yield_stress(tmp_path):
    """Two phases of equal density and viscosity mu_B, locked together by a strong drag, the
    solid (C_s = 0.6) a Bingham material of tau_y = 409 Pa: the mixture's stress is
    C_s (tau_y + mu_B gd) + C_f mu_B gd, so it flows as a Bingham layer of yield stress
    C_s tau_y (here half the bed stress) and plastic viscosity mu_B, the one-phase plug flow
    above. Measured on a 0.02 m mesh (the two-phase solve iterates Picard only; 18 s): surface
    -2.4 %, profile within 3.6 % of the plug speed (the solid alone, C_s = 1, on that mesh:
    -1.9 %, 2.8 %; on 0.01 m at a tolerance of 1e-3: +0.86 %, 1.9 %, in 220 s). Had the mixture
    yielded at tau_y itself its plug would move 9 times slower."""
    cs = 0.6
    tau = 0.5 * DRIVE * DEPTH / cs
    params = film_on_incline(alpha_deg=ALPHA, depth=DEPTH, length=4.0, h=0.02, mu=MU_B, rho=RHO,
                             propRheology=1, propYieldStress=tau, propConsistency=MU_B,
                             propRegTime=30.0, propPicardTol=1e-2, propPicardMax=150,
                             propPhases=2, propCs0=cs, propDrag=1.0e6, propMuF=MU_B, propRhoF=RHO)
    folder = tmp_path / "mixture"
    result = run_propagation(folder, params)
    assert result["steady"] and result["rheology"]["picard_capped_solves"] == 0
    s, d, u, un = film_in_slope_frame(folder, ALPHA)
    centre = np.abs(s) < 0.3
    profile, plug_speed = plug_profile(d[centre], cs * tau)
    top = centre & (d > DEPTH - 1e-6)
    assert u[top].mean() == pytest.approx(plug_speed, rel=0.04)
    assert np.max(np.abs(u[centre] - profile)) < 0.05 * plug_speed


def test_bingham_layer_thinner_than_the_plug_depth_stays_at_rest(tmp_path):
    """tau_y = 1.5 x the bed stress: h < h_p = tau_y / (rho g sin a), the layer does not flow.
    What is left is the regularisation's creep, about rho g sin(a) h^2 / (2 tau_y m): 3.3 mm/s at
    m = 10 s, 0.14 % of the 2.45 m/s of a Newtonian layer of viscosity mu_B."""
    tau = 1.5 * DRIVE * DEPTH
    result, s, d, u, un = bingham_film(tmp_path / "rest", tau, 10.0, length=2.0)
    newtonian_surface = DRIVE * DEPTH**2 / (2 * MU_B)
    creep = DRIVE * DEPTH**2 / (2 * tau * 10.0)
    centre = np.abs(s) < 0.3
    assert np.max(np.abs(u[centre])) < 2.0 * creep
    assert result["max_speed"] < 0.005 * newtonian_surface
    assert result["rheology"]["picard_iterations_max"] <= 10


@pytest.mark.slow
def test_regularisation_error_shrinks_with_the_regularisation_time(tmp_path):
    """The plug speed's excess over the ideal Bingham layer falls as m grows (measured on the
    2 m layer, h 0.01 m: +5.7 / +4.1 / +3.1 / +2.5 % at m = 3 / 10 / 30 / 100 s; the regularised
    closed form: +2.7 / +0.8 / +0.3 / +0.1 %, the rest is the layer's ends)."""
    tau = 0.5 * DRIVE * DEPTH
    excess = []
    for m in (3.0, 10.0, 30.0, 100.0):
        _, s, d, u, _ = bingham_film(tmp_path / f"m{m:g}", tau, m, length=2.0)
        top = (np.abs(s) < 0.3) & (d > DEPTH - 1e-6)
        excess.append(u[top].mean() / plug_profile(np.array([DEPTH]), tau)[1] - 1.0)
    assert all(a > b for a, b in zip(excess, excess[1:])), excess
    assert excess[0] < 0.08 and excess[-1] < 0.03


def block_on_coulomb_incline(folder, angle_deg, delta_deg, adhesion=0.0):
    """A 0.4 x 0.1 m block of a Bingham material too strong to yield under its own weight
    (tau_y 5 kPa against about 1 kPa) released on a long incline with Coulomb friction delta
    and the line's adhesion [Pa]."""
    params = sliding_block(angle_deg=angle_deg, mu=10.0, t_end=0.5, propRheology=1,
                           propYieldStress=5000.0, propConsistency=10.0, propRegTime=10.0)
    a = math.radians(angle_deg)
    tx, ty, nx, ny = math.cos(a), -math.sin(a), math.sin(a), math.cos(a)
    set_lines(params, [(0.5 * nx, 0.5 * ny, 0.0, 0.0, FRICTIONLESS, 0),
                       (0.0, 0.0, 5.0 * tx, 5.0 * ty, FRICTIONLESS, 0, 0.0,
                        (math.tan(math.radians(delta_deg)), adhesion))])
    result = run_propagation(folder, params)
    energy = energy_history(folder)
    speed = np.sqrt(2 * energy["kinetic_J_per_m"] / (1000.0 * result["area_initial"]))
    return result, energy["t_s"], speed


def test_rigid_block_slides_down_a_coulomb_incline_at_the_frictional_acceleration(tmp_path):
    """30 deg incline, delta 20 deg: a = g (sin 30 - tan 20 cos 30) = 1.81 m/s2. Measured: the
    block's speed (from its kinetic energy) is 0.3 % below a t at 0.1-0.5 s, the bed takes the
    frictional work and the budget closes. A Navier slip or a frictionless bed gives a speed that
    grows otherwise (4.9 m/s2 frictionless), a pressure-only normal stress 31 % less friction on
    a viscous block."""
    result, t, speed = block_on_coulomb_incline(tmp_path / "slides", 30.0, 20.0)
    acc = G * (math.sin(math.radians(30.0)) - math.tan(math.radians(20.0)) * math.cos(math.radians(30.0)))
    for at in (0.1, 0.25, 0.5):
        i = int(np.argmin(np.abs(t - at)))
        assert speed[i] == pytest.approx(acc * t[i], rel=0.02), at
    energy = result["energy"]
    assert abs(energy["residual"]) < 0.01 * energy["potential_released"]
    assert energy["boundary_work"] > 0.5 * energy["potential_released"]   # the bed's friction
    coulomb = result["coulomb"]
    assert coulomb["lines"] == 1 and coulomb["edges_sliding_last_solve"] == coulomb["edges_last_solve"]
    assert coulomb["capped_solves"] == 0


def exact_plug(folder, element, length=4.0):
    """The plug flow above under the exact law (r = 2 K + tau_y x 1 s, tolerance 1e-2 of tau_y)
    on the ``element`` (1 mini, 2 Taylor-Hood). Returns the surface speed's relative error, the
    profile's largest error and the spread of the plug's upper half, both over the plug speed."""
    tau = 0.5 * DRIVE * DEPTH
    params = film_on_incline(alpha_deg=ALPHA, depth=DEPTH, length=length, h=0.01, mu=MU_B, rho=RHO,
                             propRheology=1, propYieldStress=tau, propConsistency=MU_B,
                             propRegTime=30.0, propPicardTol=1e-2, propAlg=1,
                             propAlgR=2 * MU_B + tau * 1.0, propAlgMax=2000, propAlgElement=element)
    result = run_propagation(folder, params)
    rheo = result["rheology"]
    assert rheo["solver"] == "augmented_lagrangian" and rheo["capped_solves"] == 0
    s, d, u, un = film_in_slope_frame(folder, ALPHA)
    centre = np.abs(s) < 0.3
    profile, plug_speed = plug_profile(d[centre], tau)
    top = centre & (d > DEPTH - 1e-6)
    plug = centre & (d > DEPTH - 0.5 * tau / DRIVE)
    return (u[top].mean() / plug_speed - 1, np.max(np.abs(u[centre] - profile)) / plug_speed,
            np.ptp(u[plug]) / plug_speed)


def test_the_exact_bingham_law_keeps_the_plug_rigid(tmp_path):
    """rheology.solver = "augmented_lagrangian" on the plug flow above: no regularisation, so the
    plug is rigid to the iterations' tolerance and the profile is the closed form's to the mesh.
    Measured (r = 2 K + tau_y x 1 s = 265 Pa s, tolerance 1e-2 of tau_y): surface +0.19 %,
    profile within 0.79 % of the plug speed, the plug's upper half within 0.11 % of one speed,
    in 3 solves of 44 iterations on average. The regularised law at m = 30 s (above): +1.0 %,
    1.9 % and 1.65 %."""
    surface, profile, plug = exact_plug(tmp_path / "exact", 1)
    assert abs(surface) < 0.005 and profile < 0.015 and plug < 0.003


def test_rigid_block_stays_on_a_coulomb_incline_steeper_than_its_friction(tmp_path):
    """20 deg incline, delta 30 deg: at rest; what moves is the regularised Bingham block's creep
    (0.3 mm/s), no bed edge slides and the bed does next to no work (3e-6 J/m, against 28 J/m
    when it slides at 30 deg)."""
    result, t, speed = block_on_coulomb_incline(tmp_path / "rests", 20.0, 30.0)
    assert np.max(speed) < 1e-3
    assert result["coulomb"]["edges_sliding_last_solve"] == 0
    assert abs(result["energy"]["boundary_work"]) < 1e-4


def area_centroid(vtu_file) -> np.ndarray:
    """The area centroid [m] of a flow snapshot's triangles."""
    import meshio

    mesh = meshio.read(vtu_file)
    points, tri = mesh.points[:, :2], mesh.cells_dict["triangle"]
    e1, e2 = points[tri[:, 1]] - points[tri[:, 0]], points[tri[:, 2]] - points[tri[:, 0]]
    area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    return (area[:, None] * points[tri].mean(axis=1)).sum(axis=0) / area.sum()


def test_a_coulomb_line_bounds_the_traction_by_the_viscous_normal_stress_too(tmp_path):
    """A Newtonian block (500 Pa s) that spreads as it slides down a 30 deg Coulomb line, delta
    20 deg, every bed edge sliding. Its momentum along and across the line gives, from rest,
    s(t) + tan(delta) n(t) = g (sin a - tan(delta) cos a) t^2 / 2 for its centroid's
    displacements s, n, whatever its deformation, if the friction is tan(delta) times the whole
    normal stress p - 2 mu e_nn. Measured at 0.5 s: 0.4 % over (the centroid sinks 4.5 mm as
    the block spreads). With the pressure alone as N the block slides 52 % too far."""
    a, delta = math.radians(30.0), math.radians(20.0)
    params = sliding_block(angle_deg=30.0, mu=500.0, t_end=0.5)
    set_lines(params, [(0.5 * math.sin(a), 0.5 * math.cos(a), 0.0, 0.0, FRICTIONLESS, 0),
                       (0.0, 0.0, 5.0 * math.cos(a), -5.0 * math.sin(a), FRICTIONLESS, 0, 0.0,
                        (math.tan(delta), 0.0))])
    folder = tmp_path / "spreading"
    result = run_propagation(folder, params)
    coulomb = result["coulomb"]
    assert coulomb["edges_sliding_last_solve"] == coulomb["edges_last_solve"] > 10
    snapshots = sorted(folder.glob("flow_*.vtu"))
    move = area_centroid(snapshots[-1]) - area_centroid(snapshots[0])
    along = move @ np.array([math.cos(a), -math.sin(a)])
    across = move @ np.array([math.sin(a), math.cos(a)])
    assert across < -0.002                                   # it spreads: the centroid sinks
    expected = 0.5 * G * (math.sin(a) - math.tan(delta) * math.cos(a)) * 0.5**2
    assert along + math.tan(delta) * across == pytest.approx(expected, rel=0.02)


def test_a_coulomb_lines_adhesion_holds_a_block_up_to_its_closed_form_bound(tmp_path):
    """delta = 0, adhesion c on a 30 deg incline: the 0.4 m long block of 0.04 m2 slides once its
    weight along the bed, rho g A sin(a) = 196 N/m, exceeds c L: the threshold is c = 490.5 Pa.
    At c = 300 Pa it slides at a = g sin(a) - c L / (rho A) = 1.905 m/s2 (frictionless: 4.905;
    measured 0.1 % below at 0.1-0.5 s); at c = 700 Pa it stays (the regularised block's creep,
    0.44 mm/s): only the edges at its two ends, where
    the bed's traction concentrates, slide (4 of 16)."""
    weight = RHO * G * 0.04 * math.sin(math.radians(30.0))
    result, t, speed = block_on_coulomb_incline(tmp_path / "slides", 30.0, 0.0, adhesion=300.0)
    acc = G * math.sin(math.radians(30.0)) - 300.0 * 0.4 / (RHO * 0.04)
    assert weight / 0.4 == pytest.approx(490.5, rel=1e-3)
    for at in (0.25, 0.5):
        i = int(np.argmin(np.abs(t - at)))
        assert speed[i] == pytest.approx(acc * t[i], rel=0.03), at
    assert result["coulomb"]["edges_sliding_last_solve"] == result["coulomb"]["edges_last_solve"]
    result, t, speed = block_on_coulomb_incline(tmp_path / "holds", 30.0, 0.0, adhesion=700.0)
    assert np.max(speed) < 1e-3
    coulomb = result["coulomb"]
    assert coulomb["edges_sliding_last_solve"] <= coulomb["edges_last_solve"] // 4


@pytest.mark.slow
def test_bingham_slump_approaches_the_critical_deposit(tmp_path):
    """Half of a 0.2 x 0.2 m Bingham column (tau_y 20 Pa, mu_B 5 Pa s, m 100 s) slumping on a
    no-slip floor against a frictionless symmetry wall. The deposit at rest in the shallow
    (lubrication) limit has the bed stress tau_y everywhere: h = sqrt(2 tau_y (x_f - x) / (rho g)),
    x_f from the area (0.604 m). At 10 s the surface is within 12 % of it at x / x_f = 0 / 0.2 /
    0.4 / 0.6 / 0.8 and the front at 0.8-1.02 x_f, still approaching: the exact law slows as its
    stress nears the yield stress (docs/propagation-solver.md, Limits; the deposit itself is a
    rest state, test above). A Newtonian current of 5 Pa s has no such profile (mean height
    0.036 m at that length)."""
    rho, tau = 1000.0, 20.0
    params = settling_box(width=1.0, col_width=0.1, col_height=0.2, h=0.01, mu=5.0, rho=rho,
                          t_end=10.0, dt=0.01, propRheology=1, propYieldStress=tau,
                          propConsistency=5.0, propRegTime=100.0, propVtkEvery=0)
    result = run_propagation(tmp_path / "slump", params, timeout=900)
    assert result["checks"]["ok"]
    nodes = read_csv(tmp_path / "slump" / "nodes_final.csv")
    distance, height = 1.0 - np.array(nodes["x_m"]), np.array(nodes["y_m"])
    scale = math.sqrt(2 * tau / (rho * G))
    runout = (1.5 * result["area_final"] / scale) ** (2 / 3)
    assert 0.8 < distance.max() / runout < 1.02
    ratios = deposit_height_ratios(distance, height, (0.0, 0.2, 0.4, 0.6, 0.8), runout, scale)
    assert np.max(np.abs(ratios - 1.0)) < 0.12, ratios


def exact_slump(folder, element, tau=20.0, t_end=10.0):
    """The slump above (half of a 0.1 x 0.2 m column, mu_B 5 Pa s, 0.01 m mesh) under the exact
    law (r = 30 Pa s) on the ``element`` (1 mini, 2 Taylor-Hood), run to ``t_end`` s. Returns the
    result, the front over the closed form's runout x_f, the surface height over the closed
    form's at x / x_f = 0, 0.2, 0.4, 0.6 (ratios), and the node speeds at the end [m/s]."""
    rho = 1000.0
    params = settling_box(width=1.0, col_width=0.1, col_height=0.2, h=0.01, mu=5.0, rho=rho,
                          t_end=t_end, dt=0.01, propRheology=1, propYieldStress=tau,
                          propConsistency=5.0, propRegTime=100.0, propVtkEvery=0,
                          propAlg=1, propAlgR=30.0, propAlgMax=200, propAlgElement=element)
    result = run_propagation(folder, params, timeout=2400)
    assert result["checks"]["ok"] and result["rheology"]["capped_solves"] == 0
    nodes = read_csv(folder / "nodes_final.csv")
    distance, height = 1.0 - np.array(nodes["x_m"]), np.array(nodes["y_m"])
    scale = math.sqrt(2 * tau / (rho * G))
    runout = (1.5 * result["area_final"] / scale) ** (2 / 3)
    ratios = deposit_height_ratios(distance, height, (0.0, 0.2, 0.4, 0.6), runout, scale)
    speed = np.hypot(np.array(nodes["vx_m_per_s"]), np.array(nodes["vy_m_per_s"]))
    return result, distance.max() / runout, np.array(ratios), speed


def test_the_exact_bingham_slump_comes_to_rest(tmp_path):
    """The slump above with the exact law (rheology.solver = "augmented_lagrangian", r = 30 Pa s)
    on the mini element (velocity_element = "mini"): at 10 s its bulk is at rest, the median
    node speed 0.04 mm/s with under 1 % of the nodes above 1 mm/s, at the front's tip (the
    regularised law at m = 100 s: 0.23 mm/s, 68 of 272 nodes above 1 mm/s, still spreading).
    Its deposit is the closed form's to 6-9 % at x / x_f = 0 / 0.2 / 0.4 / 0.6, the front short
    of it at 0.87 x_f: the mini element's plastic stresses lock (decision 0014; the Taylor-Hood
    test below). The energy budget closes with the augmented Lagrangian's viscous terms."""
    result, front, ratios, speed = exact_slump(tmp_path / "exact", 1)
    assert 0.82 < front < 0.95
    assert np.max(np.abs(ratios - 1.0)) < 0.12, ratios
    assert np.median(speed) < 1.0e-4 and np.mean(speed > 1.0e-3) < 0.05
    energy = result["energy"]
    assert abs(energy["residual"]) < 0.01 * energy["potential_released"]


def test_the_taylor_hood_slump_stops_nearer_the_closed_form(tmp_path):
    """The exact-law slump above on the Taylor-Hood element (velocity_element = "taylor_hood",
    the default): at 10 s the front is at 0.91 x_f (mini: 0.87) and the surface +4 / +5 / +5 /
    +4 % over the closed form at x / x_f = 0 / 0.2 / 0.4 / 0.6 (mini: +6 to +9 %), and it is still
    spreading slowly: the closed form is the shallow limit, and the 2D deposit of a layer 0.08
    as thick as it is long stops short of it (decision 0014, the frozen deposits). Its
    volume correction stays under 1 %, its energy budget within 2 %."""
    result, front, ratios, speed = exact_slump(tmp_path / "taylor-hood", 2)
    assert result["rheology"]["velocity_element"] == "taylor_hood"
    assert 0.89 < front < 0.95
    assert np.max(np.abs(ratios - 1.04)) < 0.04, ratios
    assert abs(result["volume_correction_total"]) < 0.01
    energy = result["energy"]
    assert abs(energy["residual"]) < 0.02 * energy["potential_released"]


@pytest.mark.slow
def test_the_taylor_hood_slump_comes_to_rest_near_the_closed_form(tmp_path):
    """The Taylor-Hood slump above run on to 40 s: at rest (median node speed 6e-4 mm/s; allowed:
    a median of 0.01 mm/s and 0.1 mm/s at any node), its front at 0.928 x_f and its surface
    +3 / +4 / +4 / +3 % over the closed form at x / x_f = 0 / 0.2 / 0.4 / 0.6. The mini element
    stops at 0.87 x_f and +6-9 %. The
    closed form is the shallow limit: the 2D deposit, 0.08 as thick as it is long, keeps a gap
    of that order (decision 0014). 5 min."""
    result, front, ratios, speed = exact_slump(tmp_path / "taylor-hood-40", 2, t_end=40.0)
    assert 0.92 < front < 0.96
    assert np.max(np.abs(ratios - 1.03)) < 0.03, ratios
    assert np.median(speed) < 1.0e-5 and np.max(speed) < 1.0e-4
    energy = result["energy"]
    assert abs(energy["residual"]) < 0.02 * energy["potential_released"]


@pytest.mark.slow
def test_the_taylor_hood_deposit_nears_the_closed_form_as_it_thins(tmp_path):
    """The Taylor-Hood slump with half the yield stress (10 Pa), run to 60 s: its deposit, 0.05
    as thick as it is long (0.08 at 20 Pa), has nearly stopped (median node speed 0.004 mm/s)
    at 0.952 x_f with its surface +2 to +3 % (20 Pa: 0.928 x_f, +3 to +4 %, test above). The
    gap closes about as fast as the aspect ratio: the closed form is the shallow limit. The
    mini element's front stays at 0.87 x_f at both yield stresses. 7 min."""
    result, front, ratios, speed = exact_slump(tmp_path / "taylor-hood-10pa", 2, tau=10.0,
                                               t_end=60.0)
    assert 0.945 < front < 0.97
    assert np.max(np.abs(ratios - 1.02)) < 0.02, ratios
    assert np.median(speed) < 1.0e-4


def frozen_deposit(folder, factor, element):
    """The slump's closed-form deposit (tau_y 20 Pa, mu_B 5 Pa s, 0.604 m long) with its heights
    scaled by ``factor``, held still: one steady Stokes solve of the exact law on the
    ``element`` (1 mini, 2 Taylor-Hood), 0.01 m mesh. Returns the median horizontal speed of
    its nodes [m/s] and the result."""
    tau, rho, length, mu = 20.0, 1000.0, 0.604, 5.0
    scale = math.sqrt(2 * tau / (rho * G))
    q = np.linspace(0.0, 1.0, 60)
    s = length * (1 - (1 - q) ** 2)
    h = factor * scale * np.sqrt(length - s)
    params = settling_box(width=1.0, col_width=0.1, col_height=0.2, h=0.01, mu=mu, rho=rho,
                          propRheology=1, propYieldStress=tau, propConsistency=mu,
                          propVtkEvery=0, propSteady=True, propAlg=1, propAlgR=2 * mu + tau,
                          propAlgMax=5000, propPicardTol=1e-3, propAlgElement=element)
    params["propMassX"] = [1.0] + [float(1.0 - v) for v in s[:-1]] + [1.0 - length]
    params["propMassY"] = [0.0] + [float(v) for v in h[:-1]] + [0.0]
    result = run_propagation(folder, params)
    nodes = read_csv(folder / "nodes_final.csv")
    return float(np.median(np.abs(np.array(nodes["vx_m_per_s"])))), result


def test_the_mini_element_locks_a_deposit_that_the_taylor_hood_one_lets_flow(tmp_path):
    """A deposit 9 % thicker than the critical one (bed stress 19 % above tau_y in the shallow
    limit), held still for one steady solve of the exact law: on the Taylor-Hood element its
    nodes move at a median 0.56 mm/s (its surface at 0.5-0.6 mm/s, 0.3 mm/s on a 0.005 m
    mesh); on the mini element it is at rest (1e-3 mm/s), its plastic stresses locked by the P1
    part's
    incompressibility. At 0.95 times the critical one both are at rest. (Lubrication theory
    gives 2.3 mm/s at 1.09: the 2D deposit, 0.09 as thick as it is long, resists more; at
    0.02 the Taylor-Hood speeds are lubrication's within a factor 2, decision 0014.)"""
    speed_th, result = frozen_deposit(tmp_path / "th-109", 1.09, 2)
    assert result["rheology"]["capped_solves"] == 0
    assert 2e-4 < speed_th < 1.5e-3
    speed_mini, result = frozen_deposit(tmp_path / "mini-109", 1.09, 1)
    assert result["rheology"]["capped_solves"] == 0
    assert speed_mini < 0.05 * speed_th
    for element in (1, 2):
        speed, result = frozen_deposit(tmp_path / f"rest-{element}", 0.95, element)
        assert speed < 1e-6 and result["rheology"]["capped_solves"] == 0, element


def test_the_taylor_hood_exact_law_keeps_the_plug_rigid(tmp_path):
    """The plug flow with the exact law on the Taylor-Hood element, on a layer 8 m long (16 600
    triangles, 70 000 unknowns: the kept MUMPS factorisation must hold): surface +0.61 %, profile
    within 0.63 % of the plug speed, the plug's upper half within 0.09 % of one speed. On the
    4 m layer +1.2 %: the rest is the layer's free ends, as for the regularised law."""
    surface, profile, plug = exact_plug(tmp_path / "th", 2, length=8.0)
    assert abs(surface) < 0.01 and profile < 0.01 and plug < 0.003


def bingham_deposit(folder, factor, m, t_end=5.0):
    """The closed-form deposit of the slump above (tau_y 20 Pa, mu_B 5 Pa s, rho 1000, against a
    frictionless symmetry wall at x = 1 m, no-slip floor, 0.604 m long), its heights scaled by
    ``factor``, released at rest. Returns the result, the front's distance from the wall [m],
    the surface height over the profile it started from at 0, 0.1, ... 0.8 of the length (a
    ratio each), and the largest speed at the end [m/s]."""
    tau, rho, length = 20.0, 1000.0, 0.604
    scale = math.sqrt(2 * tau / (rho * G))
    s = np.linspace(0.0, length, 40)
    h = factor * scale * np.sqrt(length - s)
    params = settling_box(width=1.0, col_width=0.1, col_height=0.2, h=0.01, mu=5.0, rho=rho,
                          t_end=t_end, dt=0.01, propRheology=1, propYieldStress=tau,
                          propConsistency=5.0, propRegTime=m, propVtkEvery=0)
    params["propMassX"] = [1.0] + [float(1.0 - v) for v in s[:-1]] + [1.0 - length]
    params["propMassY"] = [0.0] + [float(v) for v in h[:-1]] + [0.0]
    result = run_propagation(folder, params)
    nodes = read_csv(folder / "nodes_final.csv")
    distance, height = 1.0 - np.array(nodes["x_m"]), np.array(nodes["y_m"])
    ratios = deposit_height_ratios(distance, height, np.linspace(0.0, 0.8, 9), length,
                                   factor * scale)
    speed = read_csv(folder / "force.csv")["max_speed_m_per_s"][-1]
    return result, distance.max(), ratios, speed


def test_the_critical_bingham_deposit_is_a_rest_state(tmp_path):
    """The slump's closed-form deposit h = sqrt(2 tau_y (x_f - x) / (rho g)), released at rest,
    stays: after 5 s its front is where it started within 1.5 % and its surface within 0.15 %,
    and it creeps at 0.02 mm/s (m = 1000 s). At m = 100 s the creep is ten times faster, the
    regularisation's share, and the surface moves by up to 1.4 % at the wall. A deposit 0.8 times as thick stays too: below the yield stress everywhere, it neither
    spreads nor thickens. A Newtonian law, or a yield stress taken too low, spreads both."""
    result, front, ratios, speed = bingham_deposit(tmp_path / "critical", 1.0, 1000.0)
    assert result["checks"]["ok"] and speed < 1e-4
    assert front == pytest.approx(0.604, rel=0.015)
    assert np.max(np.abs(ratios - 1.0)) < 0.005, ratios
    *_, speed_100 = bingham_deposit(tmp_path / "critical-m100", 1.0, 100.0)
    assert 5 * speed < speed_100 < 1e-3
    result, front, ratios, speed = bingham_deposit(tmp_path / "thin", 0.8, 100.0)
    assert speed < 5e-4 and front == pytest.approx(0.604, rel=0.015)
    assert np.max(np.abs(ratios - 1.0)) < 0.03, ratios


def granular_film(folder, alpha_deg, phi_deg):
    """A 4 m long, 0.1 m deep layer of a cohesionless granular material (tau_y = p tan(phi),
    mu_B 10 Pa s, m 10 s) on a no-slip incline, steady."""
    params = film_on_incline(alpha_deg=alpha_deg, depth=DEPTH, length=4.0, h=0.01, mu=MU_B,
                             rho=RHO, propRheology=1, propYieldStress=0.0,
                             propYieldFriction=math.tan(math.radians(phi_deg)),
                             propConsistency=MU_B, propRegTime=10.0, propPicardTol=1e-3,
                             propPicardMax=150)
    result = run_propagation(folder, params)
    s, d, u, un = film_in_slope_frame(folder, alpha_deg)
    return result, s, d, u


def test_granular_layer_flows_on_the_gravity_left_over_by_its_friction(tmp_path):
    """tau_y = p tan(phi) with p = rho g cos(a) (h - y): the yield stress takes the share
    tan(phi) / tan(a) of the shear stress at every depth, so the layer shears as a Newtonian one
    of viscosity mu_B under rho g (sin a - cos a tan phi), no plug. 30 deg, phi 20 deg: surface
    speed 0.906 m/s. Measured: +0.13 %, profile within 0.24 % of it (a 2 m layer: +2.2 %, its
    slumping ends)."""
    result, s, d, u = granular_film(tmp_path / "flows", 30.0, 20.0)
    assert result["rheology"]["yield_friction_tan"] == pytest.approx(math.tan(math.radians(20.0)))
    a = math.radians(30.0)
    drive = RHO * G * (math.sin(a) - math.cos(a) * math.tan(math.radians(20.0)))
    surface = drive * DEPTH**2 / (2 * MU_B)
    centre = np.abs(s) < 0.3
    top = centre & (d > DEPTH - 1e-6)
    assert u[top].mean() == pytest.approx(surface, rel=0.02)
    profile = drive / MU_B * (DEPTH * d[centre] - d[centre] ** 2 / 2)
    assert np.max(np.abs(u[centre] - profile)) < 0.02 * surface


def test_granular_layer_steeper_in_friction_than_its_incline_stays(tmp_path):
    """30 deg, phi 35 deg: tan(phi) > tan(a) at every depth, no layer yields. Left: creep where the
    pressure, and so the yield stress, vanish near the surface, 0.7 % of the Newtonian layer's
    speed (the free ends, cohesionless, slump)."""
    result, s, d, u = granular_film(tmp_path / "rests", 30.0, 35.0)
    newtonian_surface = DRIVE * DEPTH**2 / (2 * MU_B)
    centre = np.abs(s) < 0.3
    assert np.max(np.abs(u[centre])) < 0.02 * newtonian_surface


@pytest.mark.parametrize("flow_index", [0.5, 1.5])
def test_power_law_layer_follows_its_closed_form(tmp_path, flow_index):
    """Herschel-Bulkley without a yield stress: a power-law layer, tau = K gd^n. On the incline
    u(y) = n / (n + 1) (rho g sin a / K)^(1/n) [h^(1 + 1/n) - (h - y)^(1 + 1/n)]. K is chosen so
    that the surface speeds are 0.80 and 3.7 m/s. Measured (h 0.01 m): surface +0.75 % and
    +0.13 %; the profile within 4.5 % of the surface speed at n = 0.5 (the viscosity is one per
    triangle, and varies steeply near the bed). A Newtonian fluid of viscosity K would be 3 times
    slower at n = 0.5."""
    consistency = {0.5: 100.0, 1.5: 1.0}[flow_index]
    params = film_on_incline(alpha_deg=ALPHA, depth=DEPTH, length=2.0, h=0.01, mu=consistency,
                             rho=RHO, propRheology=2, propYieldStress=0.0,
                             propConsistency=consistency, propFlowIndex=flow_index,
                             propRegTime=100.0, propPicardTol=1e-3, propPicardMax=150)
    folder = tmp_path / f"n{flow_index:g}"
    result = run_propagation(folder, params)
    assert result["rheology"]["model"] == "herschel_bulkley"
    assert result["rheology"]["picard_capped_solves"] == 0
    s, d, u, _ = film_in_slope_frame(folder, ALPHA)
    d = np.clip(d, 0.0, DEPTH)
    n = flow_index
    scale = n / (n + 1) * (DRIVE / consistency) ** (1 / n)
    centre = np.abs(s) < 0.3
    profile = scale * (DEPTH ** (1 + 1 / n) - (DEPTH - d[centre]) ** (1 + 1 / n))
    surface = scale * DEPTH ** (1 + 1 / n)
    top = centre & (d > DEPTH - 1e-6)
    assert u[top].mean() == pytest.approx(surface, rel=0.03)
    assert np.max(np.abs(u[centre] - profile)) < 0.06 * surface


def test_herschel_bulkley_layer_flows_as_a_plug_over_a_power_law_layer(tmp_path):
    """Herschel-Bulkley with n = 0.5, K = 100 Pa s^0.5 and tau_y = half the bed stress: sheared
    below h0 = h - tau_y / (rho g sin a) = h / 2 with tau_y + K gd^n = rho g sin(a) (h - y), so
    u(y) = n / (n + 1) (rho g sin a / K)^(1/n) [h0^(1 + 1/n) - (h0 - y)^(1 + 1/n)] and the plug
    above at 0.100 m/s (8 m long layer, h 0.01 m, m 100 s). Measured: surface +0.2 %, profile
    within 1.8 % of the plug speed, the plug's upper half within 1.2 % of one speed (on a 4 m
    layer +1.7 %, 3.4 %, 3.4 %: the layer's free ends, as for the Bingham plug). Without the
    yield stress the surface moves 8 times as fast; a Bingham layer of plastic viscosity K at
    0.61 times the speed."""
    n, consistency = 0.5, 100.0
    tau = 0.5 * DRIVE * DEPTH
    params = film_on_incline(alpha_deg=ALPHA, depth=DEPTH, length=8.0, h=0.01, mu=consistency,
                             rho=RHO, propRheology=2, propYieldStress=tau,
                             propConsistency=consistency, propFlowIndex=n,
                             propRegTime=100.0, propPicardTol=1e-3, propPicardMax=150)
    folder = tmp_path / "hb"
    result = run_propagation(folder, params)
    assert result["rheology"]["picard_capped_solves"] == 0
    s, d, u, _ = film_in_slope_frame(folder, ALPHA)
    d = np.clip(d, 0.0, DEPTH)
    h0 = DEPTH - tau / DRIVE
    scale = n / (n + 1) * (DRIVE / consistency) ** (1 / n)
    centre = np.abs(s) < 0.3
    y = np.minimum(d[centre], h0)
    profile = scale * (h0 ** (1 + 1 / n) - (h0 - y) ** (1 + 1 / n))
    plug_speed = scale * h0 ** (1 + 1 / n)
    assert plug_speed == pytest.approx(0.1002, rel=1e-3)
    top = centre & (d > DEPTH - 1e-6)
    plug = centre & (d > DEPTH - 0.5 * tau / DRIVE)
    assert u[top].mean() == pytest.approx(plug_speed, rel=0.01)
    assert np.max(np.abs(u[centre] - profile)) < 0.03 * plug_speed
    assert np.ptp(u[plug]) < 0.02 * plug_speed


def test_coulomb_bed_gives_the_same_step_in_the_compiled_and_the_scripts_solve(tmp_path):
    """A Newtonian block (5000 Pa s) sliding on a Coulomb incline: the compiled step's prescribed
    traction and the script's int1d term are the same weak form, and the active set takes the
    same states, so the two runs agree to round-off."""
    runs = {}
    for kernel in (0, 1):
        params = sliding_block(angle_deg=30.0, mu=5000.0, t_end=0.2, propStokesKernel=kernel)
        a = math.radians(30.0)
        set_lines(params, [(0.5 * math.sin(a), 0.5 * math.cos(a), 0.0, 0.0, FRICTIONLESS, 0),
                           (0.0, 0.0, 5.0 * math.cos(a), -5.0 * math.sin(a), FRICTIONLESS, 0, 0.0,
                            (math.tan(math.radians(20.0)), 0.0))])
        runs[kernel] = run_propagation(tmp_path / f"k{kernel}", params)
    for key in ("kinetic", "boundary_work", "viscous_dissipation"):
        assert runs[1]["energy"][key] == pytest.approx(runs[0]["energy"][key], rel=1e-7), key
    assert runs[1]["coulomb"]["state_changes"] == runs[0]["coulomb"]["state_changes"]


def test_a_bingham_mass_landing_on_a_no_slip_bed_keeps_its_volume(tmp_path):
    """The 65 deg flume's sand as a Bingham mass (Table 1, as benchmarks/flume_rheology.py) on a
    no-slip bed, 1 s at 0.03 m, before it reaches the wall: the mass rolls onto the bed, and each
    node that lands there is snapped. With area-neutral snaps (decision 0015) those snaps add
    2.0 % of the area and the volume correction takes back 1.4 %; with the normal snap alone
    (area_neutral_snaps = false, the default) they add 7.7 % and the correction 5.7 %
    (benchmarks/landing_drift.py runs 3 s on three meshes)."""
    from orchestrator.case import load_case
    from orchestrator.stages import propagation

    sets = ['propagation.rheology.model="bingham"', "propagation.correction_limit=0.5",
            "propagation.end_time=1.0", "propagation.advanced.area_neutral_snaps=true"]
    for k in (1, 2):
        sets += [f'propagation.lines[{k}].condition="frictional"', f"propagation.lines[{k}].slip=0"]
    case = load_case(Path(__file__).resolve().parent.parent / "cases" / "flume-65" / "case.toml", sets)
    propagation.run(case, tmp_path / "flow")
    result = json.loads((tmp_path / "flow" / "result.json").read_text())
    assert result["arrival_time"] < 0                       # not at the wall yet
    assert result["area_budget"]["snap"] < 0.03 * result["area_initial"]
    assert abs(result["volume_correction_total"]) < 0.025
