"""Stage "propagation": the released mass flows down and hits the wall (``propagation.edp``).

Result values (units): peak_impact_force and peak_impact_force_windowed [N/m], peak_time,
arrival_time [s], residual_force [N/m], mass_error [-], volume_correction_total [-],
n_remeshings, nodes_inside_max, checks {...}, equivalent_viscosity [Pa s] (and the Bingham
calibration when used), plus every field of result.json. Files (the CSV columns named with
their units, orchestrator/tables.py): force.csv (t_s, force_N_per_m, viscous_N_per_m,
contact_length_m, area_m2, front_m, dt_s, ...), pressure_at_peak.csv (height_m above the wall
base, pressure_Pa at the raw peak), pressure_at_windowed_peak.csv (the same, averaged over the
force window of the windowed peak: the structure's load), wall_pressure.csv (every step in
contact), flow.pvd + flow_*.vtu.
"""
from __future__ import annotations

import math
import re
import shutil
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from shapely.geometry import LineString, Polygon

from .. import calibration, coupling, freefem, geometry, rheology, tables
from ..coupling import BoundaryLine, line_params, wall_load_measures, windowed_wall_pressure
from ..scene import slope_outline
from ..schema import MISSING as _MISSING
from ..schema import CaseError, Key, Output, Problem, Section, force_per_width, fraction
from .base import HandOverError, StageResult, read_result_json

if TYPE_CHECKING:
    from ..case import Case

NAME = "propagation"
SCRIPT = "propagation.edp"
REMESH_CODES = {"none": 0, "adapt": 1, "retriangulate": 2, "hybrid": 3, "boundary": 4}


# ---- what the stage reports (outputs.py gathers it) ----
#: Its key values, in the report's order.
OUTPUTS = [
    Output("released_area", "released area", "m2", "m² per m"),
    Output("arrival_time", "arrival time at the wall", "s", study=True),
    # the raw one-step peak is not followed by a study: a remeshing spike sets it
    force_per_width("peak_impact_force", "peak impact force"),
    Output("peak_time", "time of the peak", "s"),
    force_per_width("peak_impact_force_windowed",
                     "peak impact force, moving average (demand)", study=True),
    Output("peak_windowed_time", "time of the averaged peak", "s"),
    Output("wall_flow_height_windowed", "flow height at the wall, averaged peak", "m"),
    Output("wall_mean_pressure_windowed", "mean wall pressure over that height, averaged peak",
           "Pa", "kPa", 1e-3),
    force_per_width("peak_viscous_force", "viscous part at the peak"),
    force_per_width("residual_force", "residual force at rest", study=True),
    Output("equivalent_viscosity", "equivalent Newtonian viscosity (a yield-stress law: "
           "its consistency; in Pa s^n for herschel_bulkley)", "Pa s"),
    Output("rheology", "law of the flow (model, yield_stress_Pa, consistency_Pa_s_n, "
           "flow_index, iteration_tolerance; regularised: yield_friction_tan (tan of the "
           "pressure-dependent part's angle), regularisation_time_s, yield_stress_max_Pa, "
           "viscosity_at_rest_Pa_s, max_iterations and, per solve (propSolve call), "
           "picard_iterations_mean, _max, picard_capped_solves, picard_capped_misfit_max; "
           "augmented_lagrangian: solver, velocity_element, augmentation_Pa_s, "
           "alg_max_iterations and, per solve, iterations_mean, _max, capped_solves, "
           "capped_residual_max_Pa)", "SI"),
    Output("coulomb", "Coulomb lines: their number, the edges sliding at the end, the "
           "stick-slip changes and the iterations per step", "-"),
    Output("bingham_calibration", "Bingham calibration (Eqs. 10-11)", "SI"),
    fraction("mass_error", "mass error"),
    fraction("volume_correction_total", "total volume correction"),
    Output("checks", "run checks"),
    Output("stop_reason", "stop reason"),
    Output("steps", "time steps"),
    Output("dt_min", "smallest time step", "s"),
    Output("n_remeshings", "remeshings"),
    Output("mesh_size", "mesh size", "m"),
]

#: Every other field of its result (outputs.FIELDS).
FIELDS = [
    Output("stage", "stage that wrote the result"),
    Output("steady", "a steady solve (the script parameter propSteady, set by the solver tests only), not a time history"),
    Output("max_speed", "steady solve: largest speed", "m/s"),
    Output("wall_force", "steady solve: pressure force on the wall", "N/m"),
    Output("area_initial", "area of the mass at the start", "m2"),
    Output("area_final", "area of the mass at the end", "m2"),
    Output("area_min", "smallest area during the run", "m2"),
    Output("area_max", "largest area during the run", "m2"),
    Output("area_budget", "area changes by cause (move, project, snap, remesh and its kinds, "
           "correction, correction_abs) [m2] and the largest correction displacement [m]",
           "m2"),
    Output("raw_mass_drift", "area drift before the volume correction / initial area", "-"),
    Output("volume_correction_limit", "largest total volume correction allowed", "-"),
    Output("volume_corrections_refused", "volume corrections refused (over the limit)"),
    Output("volume_corrections_unsafe", "volume corrections that would have tangled the mesh"),
    Output("volume_corrections_dropped", "volume corrections dropped"),
    Output("boundary_corrections", "boundary corrections by kind (counts: crossed, snapped, "
           "attached, corner, released, merged, ...)"),
    Output("nodes_inside_max", "largest number of nodes inside an obstacle (must be 0)"),
    Output("nodes_inside_sum", "nodes found inside an obstacle, summed over the steps"),
    Output("final_contact_length", "wetted length of the wall at the end", "m"),
    Output("final_force", "pressure force on the wall at the end", "N/m"),
    Output("final_front", "largest abscissa of the mass at the end", "m"),
    Output("final_max_speed", "largest speed at the end", "m/s"),
    Output("force_min", "smallest pressure force on the wall", "N/m"),
    Output("total_force_min", "smallest pressure + viscous force on the wall", "N/m"),
    Output("wall_height", "height of the impacted wall line", "m"),
    Output("t_end", "simulated time reached", "s"),
    Output("dt_max", "largest time step", "s"),
    Output("dt_limit_min", "smallest time step limit (CFL, deformation)", "s"),
    Output("n_solves", "solves of a step's flow (propSolve calls; under a yield-stress law each is one or more linear solves)"),
    Output("n_release_solves", "solves repeated after nodes left a line (or, attach_on_lines, were put on one)"),
    Output("n_factorisations", "factorisations of the compiled step's system (the rest of n_solves corrected one)"),
    Output("n_release_updates", "re-solves after releases done by correcting the last factorisation"),
    Output("n_analyses", "analyses (orderings) of the compiled step's system: one per factorisation with FreeFEM's solver, one per mesh with the kept analysis"),
    Output("n_symmetric_factorisations", "factorisations of the compiled step's system in symmetric LDL^T (the rest in LU)"),
    Output("solve_residual_max", "with the kept analysis: the largest relative residual |A x - b| / |b| (max norms) of the step's solves", "-"),
    Output("n_retried_steps", "steps retried with a smaller time step"),
    Output("n_rejected_steps", "steps rejected"),
    Output("n_inverted_steps", "steps that inverted a triangle"),
    Output("n_self_crossings", "free surfaces found crossing themselves"),
    Output("n_remesh_boundary", "remeshings of kind boundary"),
    Output("n_retriangulations", "re-triangulations keeping the nodes"),
    Output("n_remesh_polygon", "remeshings from the outline polygon"),
    Output("n_remesh_failures", "remeshings that failed"),
    Output("n_remesh_skipped", "remeshings skipped"),
    Output("n_polygon_invalid", "outline polygons found invalid"),
    Output("n_snaps_skipped", "snaps to a line skipped"),
    Output("n_nodes", "mesh nodes at the end"),
    Output("n_triangles", "mesh triangles at the end"),
    Output("run_time", "CPU time of the run", "s"),
    Output("wall_clock_time", "wall-clock time of the run", "s"),
    Output("time_split", "CPU time by part (setup, solve, state, move, boundary_corrections, "
           "remeshing, record_and_volume_correction, history_and_output)", "s"),
    Output("energy", "energy budget: kinetic, potential_released, viscous_dissipation, "
           "boundary_work, correction_work, numerical_dissipation, "
           "time_stepping_dissipation, residual", "J/m"),
    Output("warnings", "warnings of the run"),
    Output("error", "error that stopped the run (empty: none)"),
    Output("calibration", "calibration of the bed slip or viscosity: parameter, target, "
           "factor, trials (factor, measured value, ok)", "SI"),
]


# ---- the case section [propagation] and its cross-checks (case.py loads it) ----
PROP_LINE = Section(
    "A rigid straight boundary line of the propagation model. The fluid lies on the LEFT of "
    "start -> end (walk along the ground with the solid on your right).",
    {
        "start": Key("point", "First end point [x, y].", unit="m"),
        "end": Key("point", "Second end point [x, y].", unit="m"),
        "condition": Key("choice", "frictional: v = 0 (the paper's highly frictional line); "
                         "frictionless: v.n = 0 (also on skew lines); slip: v.n = 0 and a "
                         "tangential traction -slip v.t (Navier); coulomb: v.n = 0 and a "
                         "tangential traction bounded by adhesion + N tan(friction_angle) (N the "
                         "flow's normal stress on the line), sticking below it.",
                         default="frictional",
                         choices=("frictional", "frictionless", "slip", "coulomb")),
        "slip": Key("float", "Navier slip coefficient (condition = slip).", unit="Pa s/m",
                    default=0.0, low=0.0),
        "friction_angle": Key("float", "Friction angle delta of the flow on the line (condition "
                              "= coulomb).", unit="deg", default=0.0, low=0.0, high=80.0),
        "adhesion": Key("float", "Adhesion of the flow on the line (condition = coulomb).",
                        unit="Pa", default=0.0, low=0.0),
        "wall": Key("bool", "This line is the impacted wall (at most one).", default=False),
    },
    table_array=True,
)

PROP_BINGHAM = Section(
    "Bingham material mapped to the equivalent Newtonian viscosity (paper Eqs. 10-11), used when "
    "propagation.viscosity is not given: mu_N = (p tan(phi) + c) / gamma* + mu_B with "
    "gamma* = path_length / (mass_length * arrival_time).",
    {
        "viscosity": Key("float", "Bingham (plastic) viscosity mu_B.", unit="Pa s", optional=True, low=0.0),
        "friction_angle": Key("float", "Friction angle phi.", unit="deg", optional=True, low=0.0, high=60.0),
        "cohesion": Key("float", "Cohesion c.", unit="Pa", default=0.0, low=0.0),
        "arrival_time": Key("float", "Expected arrival time at the wall.", unit="s", low=0.0,
                            low_open=True, optional=True),
        "path_length": Key("float", "Travel distance of the mass to the wall.", unit="m",
                           low=0.0, low_open=True, optional=True),
        "mass_length": Key("float", "Length scale of the released mass.", unit="m", low=0.0,
                           low_open=True, optional=True),
        "mean_pressure": Key("float", "Mean pressure p in a representative step; default: "
                             "rho g H / 2 with H the mass's area over its length.", unit="Pa",
                             optional=True, low=0.0),
    },
)

PROP_RHEOLOGY = Section(
    "Constitutive law of the flowing (solid) phase. newtonian: the viscosity "
    "propagation.viscosity, or the equivalent viscosity of [propagation.bingham] (paper Eqs. "
    "10-11). bingham and herschel_bulkley: a yield-stress material, tau = tau_y + K gd^n once "
    "it flows, Papanastasiou-regularised (mu = K gd^(n-1) + tau_y (1 - exp(-m gd)) / gd), its "
    "viscosity per triangle iterated within each step (Picard, then Newton): it stops by itself "
    "where the driving stress falls below tau_y, with no calibration "
    "(docs/propagation-solver.md, Viscoplastic rheology).",
    {
        "model": Key("choice", "newtonian, bingham (flow index 1) or herschel_bulkley.",
                     default="newtonian", choices=("newtonian", "bingham", "herschel_bulkley")),
        "yield_stress": Key("float", "Yield stress tau_y (with pressure_dependent: its constant "
                            "part); default: c + p tan(phi) from [propagation.bingham] "
                            "(cohesion, friction_angle and mean_pressure, as in Eq. 11), or c "
                            "with pressure_dependent. With phases = 2 it is the solid phase's: "
                            "the mixture yields at C_s tau_y.", unit="Pa", optional=True, low=0.0),
        "pressure_dependent": Key("bool", "A granular (Drucker-Prager-like) yield stress: "
                                  "tau_y = yield_stress + p tan(friction_angle) with p the local "
                                  "pressure, instead of one value for the whole mass.",
                                  default=False),
        "friction_angle": Key("float", "Friction angle of the pressure-dependent yield stress; "
                              "default: [propagation.bingham].friction_angle.", unit="deg",
                              optional=True, low=0.0, high=80.0),
        "consistency": Key("float", "Consistency K (bingham: the plastic viscosity); default: "
                           "[propagation.bingham].viscosity (Pa s; so herschel_bulkley with "
                           "flow_index != 1 must give it).", unit="Pa s^n", optional=True,
                           low=0.0, low_open=True),
        "flow_index": Key("float", "Flow index n (herschel_bulkley; bingham takes 1).",
                          default=1.0, low=0.1, high=2.0),
        "regularisation_time": Key("float", "Papanastasiou's m: the unyielded material is a "
                                   "fluid of viscosity about tau_y m, which creeps at about "
                                   "K / (tau_y m) of the plastic-viscosity flow's speed. A larger "
                                   "m is sharper and needs more iterations per step.", unit="s",
                                   default=10.0, low=0.0, low_open=True),
        "iteration_tolerance": Key("float", "A step's viscosity has converged when the viscous "
                                   "stress of its solve matches the law's within this relative "
                                   "(L2) misfit; so have its Coulomb lines when no edge changes "
                                   "between stick and slip and their bounds agree with the "
                                   "solve's normal stress within it. augmented_lagrangian: its "
                                   "stress increments are below this times tau_y on every "
                                   "triangle.", default=1.0e-2, low=0.0, low_open=True,
                                   high=0.1),
        "solver": Key("choice", "How the yield stress is met. regularised: Papanastasiou's law "
                      "above, iterated per step. augmented_lagrangian: the exact Bingham law "
                      "(bingham only; one phase, no Coulomb line, a constant yield stress), "
                      "by the augmented Lagrangian: the rigid parts have zero strain rate and "
                      "stop instead of creeping, for more solves per step.",
                      default="regularised", choices=("regularised", "augmented_lagrangian")),
        "augmentation": Key("float", "augmented_lagrangian: its parameter r; the answer does "
                            "not depend on it, the iterations do. Default: 2 K + tau_y x 1 s.",
                            unit="Pa s", optional=True, low=0.0, low_open=True),
        "velocity_element": Key("choice", "augmented_lagrangian: the velocity element. "
                                "taylor_hood: P2 velocity, P1 pressure, the stresses P1 per "
                                "triangle; a slump comes to rest within its aspect ratio of "
                                "the shallow closed-form deposit (decision 0014). mini: the P1b "
                                "element of the other laws, compiled and 4-14 times cheaper, "
                                "but its plastic stresses lock: a deposit stops 7-10 % thicker "
                                "than the critical one.",
                                default="taylor_hood", choices=("taylor_hood", "mini")),
        "alg_max_iterations": Key("int", "augmented_lagrangian: most iterations (one "
                                  "back-substitution each) of one solve; the solves that reach "
                                  "it are counted in result.json rheology.capped_solves.",
                                  default=200, low=1, high=5000),
        "max_iterations": Key("int", "Most solves of one step's viscosity (and Coulomb state; "
                              "regularised law and Newtonian flows with Coulomb lines); the "
                              "solves that reach it are counted in result.json "
                              "rheology.picard_capped_solves (a Newtonian flow: "
                              "coulomb.capped_solves).",
                              default=30, low=1, high=500),
    },
)

PROP_CALIBRATION = Section(
    "Calibration of the flow to an observed arrival time or peak force (the paper tuned the "
    "equivalent viscosity to the arrival): the viscosity, or the slip coefficient of every slip "
    "line, is multiplied by a factor searched until the arrival at the wall meets "
    "target_arrival, or the windowed peak force meets target_peak_force (give one of the two); "
    "each trial is a full run in propagation/calibration/trial-<k>/, the best one is the "
    "stage's result and calibration.trials lists them all. The arrival is assumed to grow with "
    "the factor and the peak force to fall with it; the search says so when they do not.",
    {
        "target_arrival": Key("float", "Observed arrival time at the wall to match (absent: no "
                              "calibration on the arrival).", unit="s", optional=True, low=0.0,
                              low_open=True),
        "target_peak_force": Key("float", "Observed (or design) windowed peak impact force to "
                                 "match (absent: no calibration on the force).", unit="N/m",
                                 optional=True, low=0.0, low_open=True),
        "parameter": Key("choice", "What is calibrated: the (solid) viscosity or the slip "
                         "coefficients of the slip lines.", default="viscosity",
                         choices=("viscosity", "slip")),
        "tolerance": Key("float", "Relative tolerance on the target.", default=0.05,
                         low=0.0, low_open=True, high=0.5),
        "max_trials": Key("int", "Most runs tried.", default=6, low=1, high=50),
    },
)

PROP_ADVANCED = Section(
    "Numerical settings of the flow solver that rarely need changing; each is a length or a "
    "ratio relative to the local element size h unless a unit is given "
    "(docs/propagation-solver.md).",
    {
        "snap_tolerance": Key("float", "A free node approaching a line closer than this times h "
                              "is snapped onto it.", default=0.05, low=0.0, low_open=True,
                              high=0.5),
        "attach_on_lines": Key("bool", "A free node on a line, or within snap_tolerance of it, "
                               "whose solved velocity would carry it through the line within "
                               "the step is put on the line and the step solved again (false: "
                               "it runs through and is projected back, which cuts off the area "
                               "it crossed). For yield-stress masses that come to rest on the "
                               "bed.", default=False),
        "area_neutral_snaps": Key("bool", "A node snapped onto a line also moves along it, or "
                                  "a free node nearby takes back the sliver, so that the fluid's "
                                  "area stays (false: the sliver between the node and the line "
                                  "enters or leaves the fluid). For yield-stress masses that "
                                  "roll onto their bed, whose landing fronts otherwise drift the "
                                  "volume (decision 0015 says why it is off by default).",
                                  default=False),
        "penalty": Key("float", "Penalty factor of the nodal line conditions, times "
                       "(rho/dt + mu/h^2).", default=1.0e6, low=1.0e2, high=1.0e12),
        "min_quality": Key("float", "Remesh when the worst triangle's quality (1 equilateral, "
                           "2 area / longest edge^2 / (sqrt(3)/2)) falls below this.",
                           default=0.3, low=0.0, low_open=True, high=0.9),
        "max_stretch": Key("float", "Remesh when an edge is longer than this times h.",
                           default=2.0, low=1.0, low_open=True, high=10.0),
        "alpha": Key("float", "Alpha shape of a re-triangulation: a new triangle with a "
                     "circumradius over this times h is not fluid.", default=1.5, low=0.5,
                     high=10.0),
        "alpha_keep_inside": Key("bool", "A re-triangulation keeps every triangle inside the old "
                                 "fluid domain and tests only new ones (false: a pure alpha "
                                 "shape).", default=True),
        "merge_tolerance": Key("float", "Nodes closer than this times h are merged at a "
                               "re-triangulation and at a held corner.", default=0.3, low=0.0,
                               low_open=True, high=0.9),
        "corner_hold_angle": Key("float", "With corner_hold: a node on two lines meeting at more "
                                 "than this angle is held.", unit="deg", default=20.0, low=1.0,
                                 high=89.0),
        "release_solves": Key("int", "At most so many re-solves of a step after nodes were "
                              "released from their lines (0: none; a released node keeps that "
                              "step's velocity along its line).", default=3, low=0, high=10),
        "release_update": Key("bool", "A one-phase Newtonian step without Coulomb lines "
                              "re-solved after releases corrects its "
                              "last factorisation by the released penalties (Woodbury; exact to "
                              "rounding) instead of factorising again (false: factorise again).",
                              default=True),
        "kept_analysis": Key("bool", "A one-phase step factorises with MUMPS's analysis kept "
                             "while the mesh is unchanged, in symmetric LDL^T when the system "
                             "is symmetric (false, or without MUMPS's headers: FreeFEM's MUMPS "
                             "solver, analysed and factorised in LU every time).", default=True),
    },
)

SECTION = Section(
    "The flow of the released mass down the slope and its impact (second model of the "
    "paper): a Lagrangian free-surface incompressible flow, one phase or a two-phase "
    "mixture, bounded by rigid boundary lines.",
    {
        "mass": Key("polygon", "The released mass; from the slope stage when it runs.",
                    unit="m", optional=True),
        "building_x": Key("float", "Coupled runs: abscissa of the building's uphill face in "
                          "the slope model's frame; its base is set on the ground there.",
                          unit="m", optional=True),
        "profile": Key("points", "Coupled runs: ground points [[x, y], ...] beyond the slope "
                       "model's right end, down to the building.", unit="m", default=[]),
        "runout_length": Key("float", "Coupled runs: length of the runout plane downhill of "
                             "the building.", unit="m", default=10.0, low=0.0, low_open=True),
        "ground_condition": Key("choice", "Coupled runs: condition on the ground lines (the "
                                "ground surface, the failure surface, the profile and the "
                                "runout plane); the building's faces are frictional, its "
                                "roof frictionless. As for [[propagation.lines]].condition.",
                                default="frictional",
                                choices=("frictional", "frictionless", "slip", "coulomb")),
        "ground_slip": Key("float", "Coupled runs: Navier slip coefficient of the ground lines "
                           "(ground_condition = slip); the basal analogue of Eq. 11: "
                           "rho g cos(slope) H tan(phi) / design velocity.", unit="Pa s/m",
                           default=0.0, low=0.0),
        "ground_friction_angle": Key("float", "Coupled runs: friction angle of the flow on "
                                     "the ground lines (ground_condition = coulomb).",
                                     unit="deg", default=0.0, low=0.0, high=80.0),
        "ground_adhesion": Key("float", "Coupled runs: adhesion of the flow on the ground "
                               "lines (ground_condition = coulomb).", unit="Pa", default=0.0,
                               low=0.0),
        "phases": Key("int", "1: one velocity field; 2: solid and fluid phases coupled by "
                      "drag (paper Eqs. 1-8).", default=1, low=1, high=2),
        "density": Key("float", "Density of the (solid) phase.", unit="kg/m3",
                       default=2000.0, low=1.0, high=20000.0),
        "viscosity": Key("float", "Equivalent Newtonian viscosity of the (solid) phase; "
                         "default: from [propagation.bingham].", unit="Pa s", optional=True,
                         low=0.0, low_open=True),
        "fluid_density": Key("float", "Density of the fluid phase (phases = 2).",
                             unit="kg/m3", default=1000.0, low=1.0, high=20000.0),
        "fluid_viscosity": Key("float", "Viscosity of the fluid phase (phases = 2).",
                               unit="Pa s", default=1.0e-3, low=0.0, low_open=True),
        "solid_fraction": Key("float", "Initial volume fraction of the solid phase.",
                              default=1.0, low=0.0, high=1.0),
        "drag": Key("float", "Drag coefficient K' of m_sf = K'(v_s - v_f).",
                    unit="Pa s/m2", default=0.0, low=0.0),
        "surface_tension": Key("float", "Surface tension on the free surface.", unit="N/m",
                               default=0.0, low=0.0),
        "gravity": Key("float", "Gravitational acceleration (downward).", unit="m/s2",
                       default=9.81, low=0.0, high=30.0),
        "mesh_size": Key("float", "Element size of the flowing mass (the paper: < 0.2 x "
                         "wall height).", unit="m", default=0.05, low=0.0, low_open=True),
        "wall_mesh_size": Key("float", "Element size at the impacted wall (local refinement "
                              "near it; 0 or >= mesh_size: none). The size grows linearly "
                              "to mesh_size at wall_refine_distance from the wall.", unit="m",
                              default=0.0, low=0.0),
        "wall_refine_distance": Key("float", "Distance from the wall over which the element "
                                    "size grows from wall_mesh_size to mesh_size; 0: the "
                                    "wall's length.", unit="m", default=0.0, low=0.0),
        "time_step": Key("float", "Largest time step (capped automatically by "
                         "move_fraction).", unit="s", default=0.005, low=0.0, low_open=True),
        "end_time": Key("float", "Simulated time.", unit="s", default=3.0, low=0.0,
                        low_open=True),
        "move_fraction": Key("float", "No node moves more than this fraction of its element "
                             "size in a step.", default=0.15, low=0.0, low_open=True,
                             high=1.0),
        "remesh": Key("choice", "Remeshing: boundary (re-mesh the current outline, area "
                      "kept; re-triangulate only when the topology changes), hybrid, "
                      "retriangulate (alpha shape every time), adapt, none.",
                      default="boundary",
                      choices=("boundary", "hybrid", "retriangulate", "adapt", "none")),
        "volume_correction": Key("bool", "Restore the area by moving free-surface nodes "
                                 "along their normals (logged).", default=True),
        "area_predictor": Key("bool", "Give the continuity equation the right-hand side "
                              "-dt det(grad v) of the last step, which cancels the area "
                              "drift of the explicit vertex move (second order per step), "
                              "and close a pinch of the free surface in the outline instead "
                              "of re-triangulating it. Off, the move's area drift offsets "
                              "part of the contact corrections (measured in "
                              "docs/decisions/0004-area-predictor-and-held-corners.md).",
                              default=True),
        "carry_bubble": Key("bool", "Keep the bubble part of the P1b velocity from one step "
                            "to the next while the mesh keeps its triangles, so that the "
                            "inertia acts on the whole velocity and a step dissipates only "
                            "its backward-Euler share. False drops it every step and gives "
                            "the bubble a bounded mass instead, which loses the bubble's "
                            "energy each step: a fast, low-viscosity flow is then braked "
                            "(docs/propagation-solver.md, energy budget).", default=True),
        "correction_limit": Key("float", "Stop the run when the total volume correction "
                                "exceeds this fraction of the area.", default=0.02,
                                low=0.0, low_open=True, high=1.0),
        "solid_depth": Key("float", "Thickness behind each boundary line within which a "
                           "fluid node counts as inside the solid and is projected back; "
                           "keep it below half the thinnest obstacle.", unit="m",
                           default=0.05, low=0.0, low_open=True),
        "wall_corner_fill": Key("float", "Fill a hole at the base of the impacted wall "
                                "(where it meets the ground) by the corner point when the "
                                "fluid touches the ground and the wall within 2 elements of "
                                "the corner and a node is within this many elements of it "
                                "(0: off). At a no-slip wall the flow cannot close such a "
                                "hole, and the wall's lowest element then carries no load "
                                "(docs/propagation-solver.md).", default=1.25, low=0.0,
                                high=3.0),
        "corner_hold": Key("bool", "Hold a fluid node at a concave corner of two boundary "
                           "lines (where they meet at more than 20 deg; velocity 0, as "
                           "v.n = 0 on both lines demands), stop a node sliding along "
                           "a line past it at the corner, and merge the nodes that crowd "
                           "it. Keeps the corner filled, so fewer contact corrections; "
                           "the corner node's stagnation delays the front passing it a "
                           "little (measured in "
                           "docs/decisions/0004-area-predictor-and-held-corners.md).",
                           default=True),
        "force_window": Key("float", "Width of the moving average for the windowed peak "
                            "force (so that a remeshing spike is not taken for the peak).",
                            unit="s", default=0.05, low=0.0),
        "snapshots": Key("int", "Write a .vtu every so many steps (0: first and last only).",
                         default=50, low=0),
    },
    subsections={"lines": PROP_LINE, "bingham": PROP_BINGHAM, "rheology": PROP_RHEOLOGY,
                 "calibration": PROP_CALIBRATION, "advanced": PROP_ADVANCED},
)

#: The keys that set this stage's numerical accuracy (case.NUMERICAL_KEYS).
NUMERICAL_KEYS = ("mesh_size", "wall_mesh_size", "wall_refine_distance", "time_step",
                    "move_fraction", "remesh", "volume_correction", "area_predictor",
                    "carry_bubble", "correction_limit", "solid_depth", "corner_hold",
                    "force_window")


def case_lines(case: Case) -> list[BoundaryLine]:
    return [BoundaryLine(l["start"][0], l["start"][1], l["end"][0], l["end"][1],
                         frictional=l["condition"] == "frictional", wall=l["wall"],
                         slip=float(l["slip"]) if l["condition"] == "slip" else 0.0,
                         friction=(math.tan(math.radians(l["friction_angle"]))
                                   if l["condition"] == "coulomb" else 0.0),
                         adhesion=float(l["adhesion"]) if l["condition"] == "coulomb" else 0.0)
            for l in case.section("propagation")["lines"]]


def _mean_pressure(prop: dict, mass: list) -> float:
    """p of Eq. 11 [Pa]: [propagation.bingham].mean_pressure, or rho g H / 2 with H the mass's
    area over mass_length (over the square root of its area without mass_length)."""
    b = prop["bingham"]
    if b.get("mean_pressure") is not None:
        return float(b["mean_pressure"])
    area = Polygon(mass).area
    length = b.get("mass_length") or area ** 0.5
    return rheology.mean_pressure_of_layer(prop["density"], area / length, prop["gravity"])


def yield_stress_law(case: Case, mass: list) -> dict:
    """The yield-stress law of [propagation.rheology] with its defaults filled in: yield_stress
    [Pa] (default c + p tan(phi) of [propagation.bingham]; with pressure_dependent its constant
    part, default c), yield_friction (tan of the pressure-dependent part's friction angle, 0 if
    constant), consistency [Pa s^n] (default the Bingham viscosity), flow_index,
    regularisation_time [s]; {} for a Newtonian fluid."""
    prop = case.section("propagation")
    rheo, b = prop["rheology"], prop["bingham"]
    if rheo["model"] == "newtonian":
        return {}
    tau, friction = rheo.get("yield_stress"), 0.0
    if rheo["pressure_dependent"]:
        angle = rheo.get("friction_angle")
        friction = math.tan(math.radians(angle if angle is not None else b["friction_angle"]))
        if tau is None:
            tau = b["cohesion"]
    elif tau is None:
        tau = b["cohesion"] + _mean_pressure(prop, mass) * math.tan(math.radians(b["friction_angle"]))
    consistency = rheo.get("consistency")
    if consistency is None:
        consistency = b["viscosity"]
    return {"model": rheo["model"], "yield_stress": float(tau), "yield_friction": friction,
            "consistency": float(consistency),
            "flow_index": 1.0 if rheo["model"] == "bingham" else float(rheo["flow_index"]),
            "regularisation_time": float(rheo["regularisation_time"])}


def viscosity(case: Case, mass: list) -> tuple[float, dict]:
    """The (solid) phase's Newtonian viscosity [Pa s] and, if derived, its Bingham calibration.
    For a yield-stress law: its consistency (the solver's viscosity scale) and no calibration."""
    prop = case.section("propagation")
    law = yield_stress_law(case, mass)
    if law:
        return law["consistency"], {}
    if prop.get("viscosity") is not None:
        return float(prop["viscosity"]), {}
    b = prop["bingham"]
    pressure = _mean_pressure(prop, mass)
    rate = rheology.design_shear_rate(b["path_length"], b["mass_length"], b["arrival_time"])
    cal = rheology.equivalent_viscosity(b["viscosity"], b["friction_angle"], b["cohesion"],
                                        pressure, rate)
    return cal.equivalent_viscosity, {"design_shear_rate": cal.design_shear_rate,
                                      "yield_stress": cal.yield_stress,
                                      "mean_pressure": cal.mean_pressure}


def advanced_params(advanced: dict, corner_hold: bool = True) -> dict:
    """The solver parameters of [propagation.advanced] (and corner_hold)."""
    return {
        "propSnapTol": float(advanced["snap_tolerance"]),
        "propAttach": int(bool(advanced["attach_on_lines"])),
        "propAreaNeutral": int(bool(advanced["area_neutral_snaps"])),
        "propPenalty": float(advanced["penalty"]),
        "propMinQual": float(advanced["min_quality"]),
        "propMaxStretch": float(advanced["max_stretch"]),
        "propAlpha": float(advanced["alpha"]),
        "propAlphaMode": 1 if advanced["alpha_keep_inside"] else 0,
        "propMergeTol": float(advanced["merge_tolerance"]),
        "propCornerHoldAngle": float(advanced["corner_hold_angle"]) if corner_hold else 90.0,
        "propReleaseSolves": int(advanced["release_solves"]),
        "propReleaseUpdate": int(bool(advanced["release_update"])),
        "propKeptAnalysis": int(bool(advanced["kept_analysis"])),
    }


def propagation_params(case: Case, mass: list, lines: list[BoundaryLine], mu: float) -> dict:
    """The parameters propagation.edp reads; ``mu`` is the (solid) phase's viscosity [Pa s]."""
    prop = case.section("propagation")
    params = {
        "propMassX": [float(p[0]) for p in mass], "propMassY": [float(p[1]) for p in mass],
        "propMeshSize": float(prop["mesh_size"]),
        "propWallMeshSize": float(prop["wall_mesh_size"]),
        "propWallRefineDist": float(prop["wall_refine_distance"]),
        "propRhoS": float(prop["density"]), "propMuS": mu, "propPhases": int(prop["phases"]),
        "propRhoF": float(prop["fluid_density"] if prop["phases"] == 2 else prop["density"]),
        "propMuF": float(prop["fluid_viscosity"] if prop["phases"] == 2 else mu),
        "propCs0": float(prop["solid_fraction"] if prop["phases"] == 2 else 1.0),
        "propDrag": float(prop["drag"]),
        "propGx": 0.0, "propGy": -float(prop["gravity"]),
        "propSurfaceTension": float(prop["surface_tension"]),
        "propDt": float(prop["time_step"]), "propTEnd": float(prop["end_time"]),
        "propMaxSteps": 1000000, "propMoveFraction": float(prop["move_fraction"]),
        "propSteady": False,
        "propSolidDepth": float(prop["solid_depth"]),
        "propWallCornerFill": float(prop["wall_corner_fill"]),
        "propRemeshMode": REMESH_CODES[prop["remesh"]],
        "propVolumeCorrection": bool(prop["volume_correction"]),
        "propAreaPredictor": bool(prop["area_predictor"]),
        "propCarryBubble": bool(prop["carry_bubble"]),
        # Closing a fold minimally needs the predictor: without it the re-triangulation's fill of
        # the notch is what offsets the move's drift (the 65 deg flume's correction: +2.0 %).
        "propPinch": bool(prop["area_predictor"]),
        "propCorrMaxTotal": float(prop["correction_limit"]),
        "propWallTimeLimit": 0.9 * float(case.section("run")["time_limit"]),
        "propForceWindow": float(prop["force_window"]),
        "propFrontDirX": 1.0, "propFrontDirY": 0.0,
        "propVtkEvery": int(prop["snapshots"]), "propProgressEvery": 50,
        # the compiled boundary-line kernels (plugins/slidepm_lines.cpp); 0 runs their FreeFEM
        # definitions, same bits, several times slower
        "propLinesKernel": 1,
        # the compiled one-phase step (plugins/slidepm_stokes.cpp, the bubble condensed); 0 runs
        # its FreeFEM definition, the same step to round-off, slower
        "propStokesKernel": 1,
    }
    params.update(advanced_params(prop["advanced"], prop["corner_hold"]))
    params.update(rheology_params(case, mass))
    params.update(line_params(lines))
    return params


def rheology_params(case: Case, mass: list) -> dict:
    """The parameters of the (solid) phase's law (lib/propagation_rheology.idp)."""
    law = yield_stress_law(case, mass)
    rheo = case.section("propagation")["rheology"]
    return {"propRheology": {"bingham": 1, "herschel_bulkley": 2}.get(law.get("model"), 0),
            "propYieldStress": law.get("yield_stress", 0.0),
            "propYieldFriction": law.get("yield_friction", 0.0),
            "propConsistency": law.get("consistency", 1.0),
            "propFlowIndex": law.get("flow_index", 1.0),
            "propRegTime": float(rheo["regularisation_time"]),
            "propPicardTol": float(rheo["iteration_tolerance"]),
            "propPicardMax": int(rheo["max_iterations"]),
            "propAlg": int(rheo["solver"] == "augmented_lagrangian"),
            "propAlgR": float(augmentation(law, rheo)),
            "propAlgMax": int(rheo["alg_max_iterations"]),
            "propAlgElement": {"mini": 1, "taylor_hood": 2}[rheo["velocity_element"]]}


def augmentation(law: dict, rheo: dict) -> float:
    """The augmented Lagrangian's parameter r [Pa s]: rheology.augmentation, or 2 K + tau_y x 1 s
    (K the plastic viscosity [Pa s], tau_y the yield stress [Pa]); 1 for a Newtonian fluid."""
    if rheo.get("augmentation") is not None:
        return float(rheo["augmentation"])
    if not law:
        return 1.0
    return 2.0 * law["consistency"] + law["yield_stress"] * 1.0


def _solve(case: Case, folder: Path, mass: list, lines: list[BoundaryLine], mu: float,
           progress=None) -> freefem.RunInfo:
    """One run of propagation.edp in ``folder``; the solver's own stops (return code 3) are
    raised with its diagnosis, after it wrote every output."""
    folder.mkdir(parents=True, exist_ok=True)
    params = propagation_params(case, mass, lines, mu)
    for stale in ("pressure_at_windowed_peak.csv", "wall_pressure.csv"):
        (folder / stale).unlink(missing_ok=True)  # a rerun must not hand on an older run's load
    freefem.write_params(folder / "params.idp", params, header=f"stage propagation of case {case.name}")
    try:
        return freefem.run_script(SCRIPT, folder, timeout=case.section("run")["time_limit"],
                                  override_dirs=case.script_dirs, progress=progress)
    except freefem.FreeFemError as exc:
        # Return code 3: the solver stopped itself and wrote its diagnosis into result.json.
        if exc.returncode == 3 and (folder / "result.json").is_file():
            raw = read_result_json(folder)
            raise freefem.FreeFemError(
                exc.script, 3, f"the flow solver stopped: {in_case_terms(raw.get('error', ''))}",
                exc.log_path) from None
        raise


# The script's parameters its messages name (propagation.edp), and the case keys that set them.
SCRIPT_PARAMETER_KEYS = {
    "propDt": "propagation.time_step", "propMoveFraction": "propagation.move_fraction",
    "propMeshSize": "propagation.mesh_size", "propTEnd": "propagation.end_time",
    "propCorrMaxTotal": "propagation.correction_limit",
    "propWallTimeLimit": "run.time_limit (x 0.9)", "propMaxSteps": "the step limit",
}


def in_case_terms(message: str) -> str:
    """A message of the flow script with its parameter names replaced by the case keys that set
    them, so that the advice names what a user can change."""
    return re.sub(r"\bprop[A-Z][A-Za-z]*\b",
                  lambda m: SCRIPT_PARAMETER_KEYS.get(m.group(0), m.group(0)), message)


def _scaled(case: Case, mu: float, lines: list[BoundaryLine], factor: float):
    """(viscosity, lines) with the calibrated parameter multiplied by ``factor``."""
    if case.section("propagation")["calibration"]["parameter"] == "viscosity":
        return mu * factor, lines
    return mu, [replace(l, slip=l.slip * factor) if l.slip > 0 else l for l in lines]


def _calibration_target(cal: dict) -> tuple[str, float, bool, str, str] | None:
    """(result.json key, target, grows with the factor, name, unit) of the calibration, or None."""
    if cal["target_arrival"] is not None:
        return "arrival_time", cal["target_arrival"], True, "arrival", "s"
    if cal["target_peak_force"] is not None:
        return "peak_impact_force_windowed", cal["target_peak_force"], False, "peak force", "N/m"
    return None


def _calibrate(case: Case, folder: Path, mass, lines, mu, progress) -> tuple[float, dict, list]:
    """Search the multiplier of the calibrated parameter that meets the target arrival or peak
    force; each trial runs in ``calibration/trial-<k>/``; the best one is copied into
    ``folder``."""
    cal = case.section("propagation")["calibration"]
    key, target, grows, name, unit = _calibration_target(cal)
    if cal["parameter"] == "slip" and not any(l.slip > 0 for l in lines):
        raise CaseError([Problem(str(case.path), "propagation.calibration.parameter", "slip",
                                 "needs a slip line to calibrate",
                                 "give the bed lines condition = \"slip\" (or ground_condition "
                                 "= \"slip\"), or calibrate the viscosity")])
    folders: dict[float, Path] = {}

    def measured(raw: dict) -> float | None:
        """The trial's figure; None when the mass never reached the wall."""
        arrival = raw.get("arrival_time")
        if arrival is None or arrival < 0:
            return None
        value = raw.get(key)
        return float(value) if value is not None else None

    def run_trial(factor: float):
        trial = folder / "calibration" / f"trial-{len(folders)}"
        folders[factor] = trial
        shutil.rmtree(trial, ignore_errors=True)
        trial_mu, trial_lines = _scaled(case, mu, lines, factor)
        try:
            _solve(case, trial, mass, trial_lines, trial_mu, progress)
        except freefem.FreeFemError as exc:
            if not (trial / "result.json").is_file():
                raise
            return measured(read_result_json(trial)), False, str(exc)
        raw = read_result_json(trial)
        ok = bool(raw.get("checks", {}).get("ok", False))
        return measured(raw), ok, in_case_terms(raw.get("stop_reason", ""))

    result = calibration.calibrate(run_trial, target, cal["tolerance"], cal["max_trials"],
                                   grows=grows, name=name, unit=unit)
    if result.best is None:
        raise freefem.FreeFemError(SCRIPT, 3, f"{name} calibration found no run that reached "
                                   f"the wall: {result.message}", folder / "calibration")
    shutil.copytree(folders[result.best.factor], folder, dirs_exist_ok=True)
    values = {"calibration": {
        "parameter": cal["parameter"], "target_quantity": key, "target": target,
        "target_arrival": cal["target_arrival"], "target_peak_force": cal["target_peak_force"],
        "tolerance": cal["tolerance"], "converged": result.converged, "message": result.message,
        "factor": result.best.factor,
        "trials": [{"factor": t.factor, key: t.value, "ok": t.ok, "note": t.note}
                   for t in result.trials]}}
    warnings = [] if result.converged else [f"{name} calibration: {result.message}"]
    return result.best.factor, values, warnings


def run(case: Case, folder: Path, progress=None, mass: list | None = None,
        lines: list[BoundaryLine] | None = None) -> StageResult:
    """Run alone (mass and lines from the case) or coupled (given ``mass`` and ``lines``); with
    [propagation.calibration] target_arrival or target_peak_force, calibrate first (the best
    trial is the result)."""
    folder.mkdir(parents=True, exist_ok=True)
    mass = mass or case.section("propagation")["mass"]
    lines = lines or case_lines(case)
    t0 = time.monotonic()
    mu, bingham = viscosity(case, mass)
    t_prep = time.monotonic() - t0
    extra, warnings = {}, []
    if _calibration_target(case.section("propagation")["calibration"]) is not None:
        factor, extra, warnings = _calibrate(case, folder, mass, lines, mu, progress)
        mu, lines = _scaled(case, mu, lines, factor)
        elapsed = time.monotonic() - t0 - t_prep
        script = str(freefem.resolve_script(SCRIPT, case.script_dirs))
    else:
        run_info = _solve(case, folder, mass, lines, mu, progress)
        elapsed, script = run_info.elapsed, str(run_info.script_source)
    raw = read_result_json(folder)
    values = dict(raw)
    if "stop_reason" in values:
        values["stop_reason"] = in_case_terms(values["stop_reason"])
    values.update(equivalent_viscosity=mu, bingham_calibration=bingham,
                   released_area=float(Polygon(mass).area), **extra)
    warnings = [in_case_terms(w) for w in raw.get("warnings", [])] + warnings
    files = {"force": "force.csv", "pressure_at_peak": "pressure_at_peak.csv",
             "fields": "flow.pvd", "log": "freefem.log", "script": script}
    if raw.get("arrival_time", -1) >= 0 and (folder / "wall_pressure.csv").is_file():
        heights, pressures = windowed_wall_pressure(
            folder / "wall_pressure.csv", raw["peak_windowed_time"],
            float(case.section("propagation")["force_window"]))
        with open(folder / "pressure_at_windowed_peak.csv", "w") as out:
            out.write(tables.header("pressure_at_windowed_peak.csv") + "\n")
            out.writelines(f"{h:.10g},{p:.10g}\n" for h, p in zip(heights, pressures))
        files["pressure_at_windowed_peak"] = "pressure_at_windowed_peak.csv"
        height, mean = wall_load_measures(heights, pressures)
        values.update(wall_flow_height_windowed=height, wall_mean_pressure_windowed=mean)
    checks = raw.get("checks", {})
    if checks and not checks.get("ok", False):
        failed = [k for k, v in checks.items() if k != "ok" and not v]
        advice = ("raise run.time_limit or coarsen propagation.mesh_size" if failed == ["completed"]
                  else "try a smaller propagation.time_step or move_fraction, or a finer mesh")
        warnings.append(f"run checks failed: {', '.join(failed)} ({in_case_terms(raw.get('stop_reason', ''))}); "
                        f"{advice}")
    return StageResult(NAME, folder, values,
                       timings={"prepare": t_prep, "freefem": elapsed},
                       files=files, warnings=warnings)


def inputs_from(results: dict[str, StageResult], case: Case | None) -> dict:
    """The flow's inputs from the stages before it in this run: the triggered mass and the
    scene's boundary lines from the slope stage (HandOverError when they cannot be had)."""
    if "slope" in results and case is not None:
        slope_values = results["slope"].values
        if not slope_values.get("triggered_polygon"):
            raise HandOverError("the slope stage found no triggered mass: nothing to propagate")
        failure = max((LineString(p) for p in slope_values["failure_surface"]), key=lambda g: g.length)
        ground = geometry.ground_surface(slope_outline(case.data))
        prop = case.section("propagation")
        members = [m["polygon"] for m in case.section("structure")["members"]]
        try:
            lines, _ = coupling.scene_boundary(ground, failure, prop["profile"], members,
                                               prop["building_x"], prop["runout_length"],
                                               ground_condition=prop["ground_condition"],
                                               ground_slip=prop["ground_slip"],
                                               ground_friction_angle=prop["ground_friction_angle"],
                                               ground_adhesion=prop["ground_adhesion"])
        except ValueError as exc:
            raise HandOverError(str(exc)) from None
        mass, change = coupling.initial_mass(slope_values["triggered_polygon"], prop["mesh_size"])
        if abs(change) > 0.01:
            raise HandOverError(f"cleaning the triggered polygon changed its area by "
                                f"{100 * change:.2g} %: refine propagation.mesh_size")
        return {"mass": mass, "lines": lines}
    if case is not None and "slope" not in results \
            and case.section("propagation").get("mass") is None:
        raise HandOverError("the released mass comes from the slope stage, which has not run in "
                            "this run folder: run it too (--stages slope propagation) or give "
                            "propagation.mass")
    return {}


def _coulomb_keys(prop: dict) -> list[str]:
    """The case keys that set a Coulomb condition: boundary lines and the ground of a coupled run."""
    keys = [f"propagation.lines[{k}].condition" for k, line in enumerate(prop["lines"])
            if line.get("condition") == "coulomb"]
    if prop.get("ground_condition") == "coulomb":
        keys.append("propagation.ground_condition")
    return keys


def _check_exact_bingham(fname: str, prop: dict) -> list[Problem]:
    """rheology.solver = "augmented_lagrangian": what it solves (a Bingham law with a constant
    yield stress in one phase) and what it leaves to the regularised law."""
    rheo, problems = prop["rheology"], []
    fix = 'set rheology.solver = "regularised"'
    if rheo["model"] != "bingham":
        problems.append(Problem(fname, "propagation.rheology.model", rheo["model"],
                                "the augmented Lagrangian solves the Bingham law only",
                                f'set rheology.model = "bingham", or {fix}'))
    if rheo["pressure_dependent"]:
        problems.append(Problem(fname, "propagation.rheology.pressure_dependent", True,
                                "the augmented Lagrangian takes a constant yield stress",
                                f"set pressure_dependent = false, or {fix}"))
    bingham = prop["bingham"]
    no_yield = (rheo.get("yield_stress") == 0 or (
        rheo.get("yield_stress") is None and not rheo["pressure_dependent"]
        and bingham.get("cohesion", 0.0) == 0
        and (bingham.get("friction_angle") == 0 or bingham.get("mean_pressure") == 0)))
    if no_yield:
        if rheo.get("yield_stress") == 0:
            key, value = "propagation.rheology.yield_stress", 0.0
        elif bingham.get("friction_angle") == 0:
            key, value = "propagation.bingham.friction_angle", 0.0
        else:
            key, value = "propagation.bingham.mean_pressure", 0.0
        problems.append(Problem(fname, key, value,
                                "the augmented Lagrangian measures its convergence against the "
                                "yield stress, which is 0 here (c + p tan(phi) with cohesion 0): "
                                "the law is Newtonian",
                                "give propagation.rheology.yield_stress > 0, or set "
                                'rheology.model = "newtonian"'))
    if prop["phases"] != 1:
        problems.append(Problem(fname, "propagation.phases", prop["phases"],
                                "the augmented Lagrangian runs in the one-phase step",
                                f"set phases = 1, or {fix}"))
    if prop["surface_tension"] != 0:
        problems.append(Problem(fname, "propagation.surface_tension", prop["surface_tension"],
                                "the augmented Lagrangian's steps have no surface tension",
                                f"set surface_tension = 0, or {fix}"))
    for where in _coulomb_keys(prop):
        problems.append(Problem(fname, where, "coulomb",
                                "a Coulomb line's bound needs the regularised law's viscosity "
                                "(the augmented Lagrangian has none per triangle)",
                                f'use a frictional, frictionless or slip line, or {fix}'))
    return problems


def _check_rheology(fname: str, prop: dict) -> list[Problem]:
    """[propagation.rheology]: a yield-stress law has its parameters (given, or from
    [propagation.bingham]), a Bingham law takes n = 1, the exact law's keys go with the exact
    law, and the viscosity calibration stays with the Newtonian law."""
    rheo, bingham = prop["rheology"], prop["bingham"]
    model, problems = rheo["model"], []
    default = {key: spec.default for key, spec in PROP_RHEOLOGY.keys.items()}
    if rheo["solver"] == "augmented_lagrangian" and model != "newtonian":
        for key in ("regularisation_time", "max_iterations"):
            if rheo.get(key) != default[key]:
                problems.append(Problem(fname, f"propagation.rheology.{key}", rheo[key],
                                        "is read only by the regularised law, but rheology.solver "
                                        'is "augmented_lagrangian"',
                                        f"remove {key} (the exact law's cap is alg_max_iterations), "
                                        'or set rheology.solver = "regularised"'))
    if rheo["solver"] != "augmented_lagrangian":
        for key in ("augmentation", "velocity_element", "alg_max_iterations"):
            if rheo.get(key) != default[key]:
                problems.append(Problem(fname, f"propagation.rheology.{key}", rheo[key],
                                        f"is read only by the exact law, but rheology.solver is "
                                        f'"{rheo["solver"]}"',
                                        f'set rheology.solver = "augmented_lagrangian", or remove {key}'))
    given = [k for k in ("yield_stress", "consistency", "friction_angle") if rheo.get(k) is not None]
    if rheo["pressure_dependent"]:
        given.append("pressure_dependent")
    if rheo["solver"] != "regularised":
        given.append("solver")
    if model == "newtonian":
        read = ("flow_index", "regularisation_time") + (
            () if _coulomb_keys(prop) else ("max_iterations", "iteration_tolerance"))
        given += [k for k in read if rheo[k] != default[k]]
        for key in given:
            law = '"herschel_bulkley"' if key == "flow_index" else '"bingham" (or "herschel_bulkley")'
            why = ("is set but the law is newtonian, which does not read it"
                   + ("" if key not in ("max_iterations", "iteration_tolerance")
                      else " (it reads them only for Coulomb lines, and there are none)"))
            problems.append(Problem(fname, f"propagation.rheology.{key}", rheo[key], why,
                                    f"set rheology.model = {law}, or remove {key}"))
        return problems
    if rheo.get("friction_angle") is not None and not rheo["pressure_dependent"]:
        problems.append(Problem(fname, "propagation.rheology.friction_angle",
                                rheo["friction_angle"], "is read only by a pressure-dependent "
                                "yield stress", "set rheology.pressure_dependent = true, or remove "
                                "friction_angle"))
    if model == "bingham" and rheo["flow_index"] != 1.0:
        problems.append(Problem(fname, "propagation.rheology.flow_index", rheo["flow_index"],
                                "a Bingham material has the flow index 1",
                                'remove flow_index, or set model = "herschel_bulkley"'))
    if rheo["pressure_dependent"] and rheo.get("friction_angle") is None \
            and bingham.get("friction_angle") is None:
        problems.append(Problem(fname, "propagation.rheology.friction_angle", _MISSING,
                                "a pressure-dependent yield stress needs a friction angle",
                                "give propagation.rheology.friction_angle in deg, or "
                                "[propagation.bingham] friction_angle"))
    if (rheo.get("yield_stress") is None and not rheo["pressure_dependent"]
            and bingham.get("friction_angle") is None):
        problems.append(Problem(fname, "propagation.rheology.yield_stress", _MISSING,
                                f"the {model} law has no yield stress",
                                "give propagation.rheology.yield_stress in Pa, or "
                                "[propagation.bingham] friction_angle (and cohesion)"))
    if model == "herschel_bulkley" and rheo["flow_index"] != 1.0 and rheo.get("consistency") is None:
        problems.append(Problem(fname, "propagation.rheology.consistency", _MISSING,
                                f"a Herschel-Bulkley law with flow_index = {rheo['flow_index']} "
                                "needs its consistency K in Pa s^n: [propagation.bingham] "
                                "viscosity is in Pa s, a Bingham material's (n = 1)",
                                "give propagation.rheology.consistency in Pa s^n"))
    elif rheo.get("consistency") is None and not bingham.get("viscosity"):
        problems.append(Problem(fname, "propagation.rheology.consistency",
                                bingham.get("viscosity", _MISSING),
                                f"the {model} law has no consistency (plastic viscosity): "
                                "[propagation.bingham] viscosity is absent or 0",
                                "give propagation.rheology.consistency in Pa s^n (> 0), or "
                                "[propagation.bingham] viscosity > 0"))
    if rheo["solver"] == "augmented_lagrangian":
        problems.extend(_check_exact_bingham(fname, prop))
    if prop.get("viscosity") is not None:
        problems.append(Problem(fname, "propagation.viscosity", prop["viscosity"],
                                f"is a Newtonian viscosity, but the {model} law is chosen",
                                'remove propagation.viscosity, or set rheology.model = "newtonian"'))
    calibration = prop["calibration"]
    calibrated = (calibration.get("target_arrival") is not None
                  or calibration.get("target_peak_force") is not None)
    if calibrated and calibration["parameter"] == "viscosity":
        problems.append(Problem(fname, "propagation.calibration.parameter", "viscosity",
                                f"scales a Newtonian viscosity, but the {model} law is chosen",
                                'calibrate parameter = "slip", or set rheology.model = "newtonian"'))
    return problems


def check(data: dict, fname: str, problems: list[Problem]) -> None:
    prop = data["propagation"]
    stages = data["case"]["stages"]
    if prop.get("mass") is None and "slope" not in stages:
        problems.append(Problem(fname, "propagation.mass", _MISSING,
                                "no released mass: the slope stage does not run and none is given",
                                "give propagation.mass = [[x, y], ...] or add the slope stage"))
    if "slope" in stages:
        if prop.get("building_x") is None:
            problems.append(Problem(fname, "propagation.building_x", _MISSING,
                                    "the mass comes from the slope stage but the building's "
                                    "position is not given",
                                    "give propagation.building_x, the abscissa of its uphill face"))
        if not data["structure"]["members"]:
            problems.append(Problem(fname, "structure.members", _MISSING,
                                    "the flow needs the building's outline", "describe the "
                                    "building with [[structure.members]]"))
    if (prop["ground_condition"] == "coulomb" and prop["ground_friction_angle"] == 0
            and prop["ground_adhesion"] == 0):
        problems.append(Problem(fname, "propagation.ground_friction_angle", 0.0,
                                "coulomb ground lines without friction or adhesion are frictionless",
                                "give ground_friction_angle in deg (or ground_adhesion in Pa), or "
                                'set ground_condition = "frictionless"'))
    for key in ("ground_friction_angle", "ground_adhesion"):
        if prop[key] > 0 and prop["ground_condition"] != "coulomb":
            problems.append(Problem(fname, f"propagation.{key}", prop[key],
                                    "is set but propagation.ground_condition is not coulomb",
                                    f'set ground_condition = "coulomb" or remove {key}'))
    if prop["ground_slip"] > 0 and prop["ground_condition"] != "slip":
        problems.append(Problem(fname, "propagation.ground_slip", prop["ground_slip"],
                                "is set but propagation.ground_condition is not slip",
                                'set ground_condition = "slip" or remove ground_slip'))
    bingham = prop["bingham"]
    problems.extend(_check_rheology(fname, prop))
    needed = ("viscosity", "friction_angle", "arrival_time", "path_length", "mass_length")
    if (prop["rheology"]["model"] == "newtonian" and prop.get("viscosity") is None
            and any(bingham.get(k) is None for k in needed)):
        missing = [k for k in needed if bingham.get(k) is None]
        problems.append(Problem(fname, "propagation.viscosity", _MISSING,
                                "no viscosity: neither propagation.viscosity nor a complete "
                                f"[propagation.bingham] (missing {', '.join(missing)})",
                                "give propagation.viscosity in Pa s, or the Bingham keys"))
    lines = prop["lines"]
    if not lines and "slope" not in stages:
        problems.append(Problem(fname, "propagation.lines", _MISSING, "no boundary lines",
                                "add [[propagation.lines]] blocks (ground, walls)"))
    walls = [i for i, l in enumerate(lines) if l["wall"]]
    if len(walls) > 1:
        problems.append(Problem(fname, f"propagation.lines[{walls[1]}].wall", True,
                                "a second impacted wall", "flag one line as the wall"))
    for i, line in enumerate(lines):
        if line["start"] == line["end"]:
            problems.append(Problem(fname, f"propagation.lines[{i}]", line["start"],
                                    "has zero length", "give two different end points"))
        if line["condition"] != "slip" and line["slip"] > 0:
            problems.append(Problem(fname, f"propagation.lines[{i}].slip", line["slip"],
                                    "is set on a line whose condition is not slip",
                                    'set condition = "slip" or remove slip'))
        for key in ("friction_angle", "adhesion"):
            if line["condition"] != "coulomb" and line[key] > 0:
                problems.append(Problem(fname, f"propagation.lines[{i}].{key}", line[key],
                                        "is set on a line whose condition is not coulomb",
                                        f'set condition = "coulomb" or remove {key}'))
        if line["condition"] == "coulomb" and line["friction_angle"] == 0 and line["adhesion"] == 0:
            problems.append(Problem(fname, f"propagation.lines[{i}].friction_angle", 0.0,
                                    "a coulomb line without friction or adhesion is frictionless",
                                    'give friction_angle in deg (or adhesion in Pa), or set '
                                    'condition = "frictionless"'))
    mass = prop.get("mass")
    if mass is not None and lines:
        poly = Polygon(mass)
        core = poly.buffer(-1e-4 * math.sqrt(poly.area))  # a mass resting on a line is fine
        for i, line in enumerate(lines):
            seg = LineString([line["start"], line["end"]])
            if seg.intersects(core):
                problems.append(Problem(fname, f"propagation.lines[{i}]", [line["start"], line["end"]],
                                        "cuts through the released mass",
                                        "move the line or the mass so that the mass lies beside it"))
