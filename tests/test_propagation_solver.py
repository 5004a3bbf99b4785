"""Stage-2 propagation solver (freefem_scripts/propagation.edp) against closed-form values
(../shared/reference/README.md, "Propagation") and conservation checks.

Each test runs one small FreeFEM job (seconds to about a minute)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from propagation_fixtures import (film_in_slope_frame, film_on_incline, flume, read_csv,
                                  run_propagation,
                                  settling_box)

G = 9.81


def test_settled_column_gives_hydrostatic_wall_force_within_3_percent(tmp_path):
    """A column released in a closed box settles; the force on the (frictionless) right wall
    equals rho g h^2 / 2 with h the final depth (reference: 'fluid at rest against a wall')."""
    rho, width = 1000.0, 1.0
    res = run_propagation(tmp_path / "box", settling_box(rho=rho, width=width, t_end=2.0), timeout=240)
    depth = res["area_final"] / width
    exact = rho * G * depth**2 / 2
    assert res["final_max_speed"] < 0.05          # settled (started at ~1 m/s)
    assert res["residual_force"] == pytest.approx(exact, rel=0.03)
    assert res["final_force"] == pytest.approx(exact, rel=0.03)
    # the force rose above hydrostatic while the column slumped (dynamic load), and the
    # pressure profile at rest is linear in depth
    assert res["peak_impact_force"] > exact
    assert res["arrival_time"] > 0
    assert res["nodes_inside_max"] == 0
    assert abs(res["mass_error"]) < 0.01
    force = read_csv(tmp_path / "box" / "force.csv")
    assert force["t_s"][-1] == pytest.approx(2.0)


def _notched_column(fill: float) -> dict:
    """A 1 m column at rest against a no-slip impacted wall, with a 0.1 m notch at the wall's
    base (a hole that a free-surface chain of two edges bridges: the flow cannot fill it, as the
    velocity vanishes at the wall)."""
    p = settling_box(width=1.0, col_width=1.0, col_height=1.0, h=0.1, mu=1000.0, t_end=0.1,
                     dt=0.02, propWallCornerFill=fill, propForceWindow=0.02)
    p.update(propMassX=[0.0, 0.9, 0.95, 1.0, 1.0, 0.0], propMassY=[0.0, 0.0, 0.05, 0.1, 1.0, 1.0])
    p["propLineType"][1] = 0                    # the wall no-slip, like a building's
    return p


def test_a_hole_at_the_base_of_the_wall_is_filled_and_the_wall_carries_its_load(tmp_path):
    """Hydrostatic wall force rho g d^2 / 2 (d = area / width) within 3 % once the hole at the
    wall's base is filled (the volume correction gives the wedge back: 0.5 % of the area); without
    the fill the lowest 0.1 m of the wall stays dry and the force is 10 % low."""
    rho = 1000.0
    filled = run_propagation(tmp_path / "fill", _notched_column(1.25), timeout=240)
    left = run_propagation(tmp_path / "nofill", _notched_column(0.0), timeout=240)
    depth = filled["area_final"] / 1.0
    exact = rho * G * depth**2 / 2
    assert filled["boundary_corrections"]["wall_corner_holes_filled"] == 1
    assert filled["final_force"] == pytest.approx(exact, rel=0.03)
    assert left["boundary_corrections"]["wall_corner_holes_filled"] == 0
    assert left["final_force"] < 0.95 * exact
    assert abs(filled["mass_error"]) < 0.01 and filled["nodes_inside_max"] == 0


def test_area_predictor_cancels_the_drift_of_the_vertex_move(tmp_path):
    """Moving the vertices by dt v changes the area by dt^2 int det(grad v) even when v is
    discretely divergence-free: a slumping column (the settling box, first 0.4 s) loses 0.15 %
    in its moves. With the continuity right-hand side -dt det(grad v^n) (propAreaPredictor) the
    loss is third order per step: measured 0.002 %, and the raw drift of all operations drops
    from 0.25 % to 0.02 %."""
    runs = {pred: run_propagation(tmp_path / str(pred),
                                  settling_box(t_end=0.4, dt=0.01, propAreaPredictor=pred),
                                  timeout=240)
            for pred in (False, True)}
    move = {pred: r["area_budget"]["move"] / r["area_initial"] for pred, r in runs.items()}
    assert move[False] < -1e-3
    assert abs(move[True]) < 0.05 * abs(move[False])
    assert abs(runs[True]["raw_mass_drift"]) < 1e-3
    assert abs(runs[True]["mass_error"]) < 1e-6


def test_film_on_incline_surface_velocity_within_5_percent(tmp_path):
    """Steady Stokes solve (propSteady) of a thin layer on a frictional skew line (30 deg):
    surface velocity g sin(a) d^2 / (2 nu) and the half-parabola profile, away from the ends."""
    alpha, depth, mu, rho = 30.0, 0.05, 10.0, 1000.0
    folder = tmp_path / "film"
    res = run_propagation(folder, film_on_incline(alpha_deg=alpha, depth=depth, mu=mu, rho=rho))
    assert res["steady"]
    s, d, u, _ = film_in_slope_frame(folder, alpha)
    a = math.radians(alpha)
    nu = mu / rho
    us = G * math.sin(a) * depth**2 / (2 * nu)
    centre = np.abs(s) < 0.1
    top = centre & (d > depth - 1e-6)
    assert top.sum() >= 5
    assert u[top].mean() == pytest.approx(us, rel=0.05)
    inner = centre & (d > 0.1 * depth) & (d < 0.9 * depth)
    profile = G * math.sin(a) / nu * (depth * d[inner] - d[inner] ** 2 / 2)
    assert np.max(np.abs(u[inner] - profile)) < 0.05 * us
    # no velocity normal to the bed, none at the bed (frictional line)
    bed = centre & (d < 1e-6)
    assert np.max(np.abs(u[bed])) < 1e-6 * us


@pytest.fixture(scope="module")
def flume_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("flume")
    params = flume(angle_deg=45.0, travel=0.1, runout=0.1, h=0.02, dt=0.01, t_end=2.0,
                    propVtkEvery=25)
    return run_propagation(folder / "run", params, timeout=300)


def test_flume_never_leaves_a_node_in_an_obstacle(flume_run):
    res = flume_run
    assert res["nodes_inside_max"] == 0 and res["nodes_inside_sum"] == 0
    assert res["boundary_corrections"]["crossed"] > 0     # the check had work to do


def test_flume_conserves_area_within_1_percent(flume_run):
    """Area (mass) within 1 % over the whole run. The volume correction (free-surface nodes moved
    along their normals, propVolumeCorrection) is part of the scheme; it must stay a small fix of
    a small drift: the raw drift of the other operations (move O(dt^2) per step, projection,
    snapping, remeshing; area_budget) below 3 %, every step's change below the 2 % refusal limit,
    and the correction moving no node by more than 0.1 h."""
    res = flume_run
    assert abs(res["mass_error"]) < 0.01
    assert abs(res["area_final"] / res["area_initial"] - 1) < 0.01
    budget = res["area_budget"]
    raw = budget["move"] + budget["project"] + budget["snap"] + budget["remesh"]
    assert raw / res["area_initial"] == pytest.approx(res["raw_mass_drift"], abs=1e-9)
    assert abs(res["raw_mass_drift"]) < 0.03
    assert res["volume_correction_total"] == pytest.approx(-res["raw_mass_drift"], abs=0.01)
    assert res["volume_corrections_refused"] == 0
    assert budget["correction_max_displacement"] < 0.1 * 0.02
    # the history agrees: every logged area within 1 % of the initial one
    force = read_csv(f"{res['folder']}/force.csv")
    assert max(abs(a / res["area_initial"] - 1) for a in force["area_m2"]) < 0.01


def test_flume_hits_the_wall_and_records_the_impact(flume_run):
    res = flume_run
    assert res["arrival_time"] > 0
    assert res["peak_impact_force"] > 0
    assert res["peak_time"] >= res["arrival_time"]
    # the deposit against the wall carries about its hydrostatic load: p(base) ~ rho g depth
    # and the force within 25 % of rho g depth^2 / 2 (depth from the pressure at the base)
    assert res["peak_impact_force_windowed"] <= res["peak_impact_force"] + 1e-9
    folder = res["folder"]
    force = read_csv(f"{folder}/force.csv")
    assert len(force["t_s"]) == res["steps"]
    assert max(force["force_N_per_m"]) == pytest.approx(res["peak_impact_force"])
    profile = read_csv(f"{folder}/pressure_at_peak.csv")
    assert len(profile["height_m"]) >= 2
    # the profile integrates to the peak force (trapezoidal rule = exact for P1 pressure)
    h, p = np.array(profile["height_m"]), np.array(profile["pressure_Pa"])
    assert np.trapezoid(p, h) == pytest.approx(res["peak_impact_force"], rel=0.02)
    depth = p[0] / (1379.0 * G)
    assert res["peak_impact_force"] == pytest.approx(1379.0 * G * depth**2 / 2, rel=0.25)
    assert (tmp := __import__("pathlib").Path(folder) / "flow.pvd").is_file()
    assert "flow_0000.vtu" in tmp.read_text()


def test_viscous_current_on_a_no_slip_incline_follows_huppert(tmp_path):
    """The paper's frictional (v = 0) bed: a viscous block released on a 45 deg no-slip incline
    spreads as a gravity current whose front, in lubrication theory (Huppert 1982, Nature 300,
    427), is at x_N = (9 A^2 g sin(a) t / (4 nu))^(1/3) from the rear of the mass (A the area per
    unit width). Measured (h 0.015, dt 0.005, area predictor on): the front, along the incline,
    is 1.3 / 4.8 / 6.5 % ahead of x_N at t = 1 / 2 / 3 s, and grows as t^0.379 instead of
    t^(1/3): the tail peels off the bed where the fluid pulls away from it (released nodes), so
    the mass is shorter and thicker than the similarity profile (docs/propagation-solver.md,
    "No-slip bed"). Checked: the run ends with its checks, the bed nodes do not move, the move
    keeps area (predictor), the front within 10 % of x_N and its growth exponent within 0.06 of
    1/3. The same at h 0.0075 within 0.4 %. The flume cases' slip bed (beta 462 Pa s/m) slides
    the block as a whole: 79 % ahead of x_N at 0.5 s, 148 % at 1 s; it fails both checks."""
    rho, mu, angle, travel, box_length = 1379.0, 70.3, 45.0, 1.8, 0.3
    folder = tmp_path / "current"
    res = run_propagation(folder, flume(angle_deg=angle, travel=travel, box_length=box_length,
                                        h=0.015, mu=mu, rho=rho, dt=0.005, t_end=3.0,
                                        propAreaPredictor=True, propMoveFraction=0.15),
                          timeout=300)
    assert res["checks"]["no_error"] and res["t_end"] == pytest.approx(3.0)
    assert res["nodes_inside_max"] == 0 and abs(res["mass_error"]) < 0.01
    assert abs(res["area_budget"]["move"]) < 1e-3 * res["area_initial"]
    assert abs(res["raw_mass_drift"]) < 0.01
    assert res["arrival_time"] < 0                      # 1.8 m to go: far from the wall
    nodes = read_csv(folder / "nodes_final.csv")
    incline = np.array(nodes["line"]) == 1              # flume()'s second line
    assert incline.sum() >= 10
    speed = np.hypot(np.array(nodes["vx_m_per_s"]), np.array(nodes["vy_m_per_s"]))
    assert np.max(speed[incline]) < 1e-6
    force = read_csv(folder / "force.csv")
    t = np.array(force["t_s"])
    rear = -(travel + box_length)                        # the block's rear along the incline
    front = np.array(force["front_m"]) - rear              # the front direction is the incline's
    k = 9 * res["area_initial"] ** 2 * G * math.sin(math.radians(angle)) / (4 * mu / rho)
    at = {s: front[np.argmin(np.abs(t - s))] for s in (1.0, 2.0, 3.0)}
    for s, x in at.items():
        assert x / (k * s) ** (1 / 3) == pytest.approx(1.0, abs=0.10), s
    exponent = math.log(at[3.0] / at[1.0]) / math.log(3.0)
    assert exponent == pytest.approx(1 / 3, abs=0.06)
