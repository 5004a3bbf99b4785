"""Parameter sets and a runner for the stage-2 propagation solver (freefem_scripts/propagation.edp).

Geometry helpers return boundary lines as (x0, y0, x1, y1, type, wall[, slip]) with the fluid on
the LEFT of (x0, y0) -> (x1, y1); type 0 = frictional (v = 0), 1 = frictionless (v.n = 0);
slip = Navier slip coefficient beta [Pa s/m] of a frictionless line (tangential traction
-beta v.t; 0 = none).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from orchestrator.stages.propagation import PROP_ADVANCED
from orchestrator.freefem import FreeFemError, run_script, write_params
from orchestrator.stages.propagation import REMESH_CODES, advanced_params
from orchestrator.tables import read_table

FRICTIONAL, FRICTIONLESS = 0, 1


def default_params() -> dict:
    """Every parameter propagation.edp reads, with test defaults (SI units); the area predictor,
    pinch closure, corner hold, carried bubble, compiled step and [propagation.advanced] as the
    case defaults set them. The law's are test values, not the case defaults: propRegTime 100 s
    (the case: 10 s) and propAlgElement 1, the mini element (the case: Taylor-Hood)."""
    advanced = {key: spec.default for key, spec in PROP_ADVANCED.keys.items()}
    return {**_base_params(), **advanced_params(advanced)}


def _base_params() -> dict:
    return {
        "propMassX": [0.0, 1.0, 1.0, 0.0], "propMassY": [0.0, 0.0, 1.0, 1.0],
        "propMeshSize": 0.1, "propWallMeshSize": 0.0, "propWallRefineDist": 0.0,
        "propRhoS": 1000.0, "propMuS": 1.0, "propPhases": 1,
        "propRheology": 0, "propYieldStress": 0.0, "propYieldFriction": 0.0, "propConsistency": 1.0, "propFlowIndex": 1.0,
        "propRegTime": 100.0, "propPicardTol": 1e-2, "propPicardMax": 30,
        "propRhoF": 1000.0, "propMuF": 1.0, "propCs0": 1.0, "propDrag": 0.0,
        "propGx": 0.0, "propGy": -9.81, "propSurfaceTension": 0.0,
        "propDt": 0.01, "propTEnd": 0.1, "propMaxSteps": 100000, "propMoveFraction": 0.3, "propAttach": 0, "propAreaNeutral": 0, "propAlg": 0, "propAlgR": 1.0, "propAlgMax": 200,
        "propAlgElement": 1,
        "propSteady": False,
        "propLineX0": [], "propLineY0": [], "propLineX1": [], "propLineY1": [],
        "propLineType": [], "propLineWall": [], "propLineSlip": [],
        "propLineFriction": [], "propLineAdhesion": [],
        "propSolidDepth": 0.05, "propWallCornerFill": 0.0,
        "propRemeshMode": REMESH_CODES["boundary"], "propVolumeCorrection": True,
        "propCorrMaxTotal": 0.02, "propWallTimeLimit": 0.0, "propAreaPredictor": True, "propPinch": True,
        "propCarryBubble": True,
        "propForceWindow": 0.05, "propFrontDirX": 1.0, "propFrontDirY": 0.0,
        "propVtkEvery": 0, "propProgressEvery": 50, "propLinesKernel": 1, "propStokesKernel": 1,
    }


def set_lines(params: dict, lines: list[tuple]) -> dict:
    params["propLineX0"] = [float(l[0]) for l in lines]
    params["propLineY0"] = [float(l[1]) for l in lines]
    params["propLineX1"] = [float(l[2]) for l in lines]
    params["propLineY1"] = [float(l[3]) for l in lines]
    params["propLineType"] = [int(l[4]) for l in lines]
    params["propLineWall"] = [int(l[5]) for l in lines]
    # optional 7th entry: Navier slip coefficient beta [Pa s/m] of a frictionless line
    params["propLineSlip"] = [float(l[6]) if len(l) > 6 else 0.0 for l in lines]
    # optional 8th entry: Coulomb friction (tan delta, adhesion [Pa]) of a frictionless line
    params["propLineFriction"] = [float(l[7][0]) if len(l) > 7 else 0.0 for l in lines]
    params["propLineAdhesion"] = [float(l[7][1]) if len(l) > 7 else 0.0 for l in lines]
    return params


def with_new_parameters(recorded: dict) -> dict:
    """Parameters recorded by an older version (a run folder's, a benchmark's data) with those
    added since at their defaults: the scalars of default_params(), the Coulomb arrays of every
    line at 0 (none)."""
    params = {**default_params(), **recorded}
    for key in ("propLineFriction", "propLineAdhesion"):
        if key not in recorded:
            params[key] = [0.0] * len(params["propLineX0"])
    return params


def run_propagation(workdir: Path, params: dict, timeout: float = 300.0,
                    allow_error: bool = False) -> dict:
    """Write params.idp, run propagation.edp, return result.json plus 'wall_time'.

    The script exits with code 3 after writing result.json when the run stopped with an error
    (result['error'], result['checks']['no_error'] false). With allow_error that result is
    returned (with 'freefem_error' set); otherwise the FreeFemError is raised."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    write_params(workdir / "params.idp", params, header="propagation test")
    start = time.monotonic()
    try:
        run_script("propagation.edp", workdir, timeout=timeout)
        failure = None
    except FreeFemError as exc:
        if not (allow_error and (workdir / "result.json").is_file()):
            raise
        failure = str(exc)
    result = json.loads((workdir / "result.json").read_text())
    result["freefem_error"] = failure
    result["wall_time"] = time.monotonic() - start
    result["folder"] = str(workdir)
    return result


def read_csv(path: Path) -> dict[str, list[float]]:
    """The columns of one of the stage's CSV tables by their names with units (``t_s``,
    ``force_N_per_m``: orchestrator/tables.py); {} when it has no row."""
    columns = read_table(path)
    if not any(len(c) for c in columns.values()):
        return {}
    return {k: c.tolist() for k, c in columns.items()}


# ------------------------------------------------------------------------------------------
# cases
# ------------------------------------------------------------------------------------------
def settling_box(width=1.0, col_width=0.5, col_height=0.8, h=0.04, mu=200.0, rho=1000.0,
                 t_end=2.0, dt=0.02, **over) -> dict:
    """A column of fluid released in a closed box (floor frictional, walls frictionless);
    the right wall is the impacted wall. Final depth = col_width * col_height / width."""
    p = default_params()
    p.update(propMassX=[width - col_width, width, width, width - col_width],
             propMassY=[0.0, 0.0, col_height, col_height],
             propMeshSize=h, propRhoS=rho, propMuS=mu, propRhoF=rho, propMuF=mu,
             propDt=dt, propTEnd=t_end, propSolidDepth=0.2, propForceWindow=0.2)
    top = 2.0 * col_height
    set_lines(p, [(0.0, 0.0, width, 0.0, FRICTIONAL, 0),        # floor
                  (width, 0.0, width, top, FRICTIONLESS, 1),    # right wall (impacted)
                  (0.0, top, 0.0, 0.0, FRICTIONLESS, 0)])       # left wall
    p.update(over)
    return p


def film_on_incline(alpha_deg=30.0, depth=0.05, length=1.0, h=0.005, mu=10.0, rho=1000.0,
                    slip=0.0, **over) -> dict:
    """A thin layer on a skew incline through the origin (steady Stokes check): frictional, or
    with slip > 0 frictionless with the Navier slip coefficient beta = slip [Pa s/m]."""
    a = math.radians(alpha_deg)
    tx, ty = math.cos(a), -math.sin(a)       # down the slope
    nx, ny = -ty, tx                         # normal into the fluid (left of t)
    x0, y0 = -0.5 * length * tx, -0.5 * length * ty
    pts = [(x0, y0), (x0 + length * tx, y0 + length * ty),
           (x0 + length * tx + depth * nx, y0 + length * ty + depth * ny),
           (x0 + depth * nx, y0 + depth * ny)]
    p = default_params()
    p.update(propMassX=[q[0] for q in pts], propMassY=[q[1] for q in pts], propMeshSize=h,
             propRhoS=rho, propMuS=mu, propRhoF=rho, propMuF=mu, propSteady=True,
             propSolidDepth=0.05)
    ext = 0.5 * length
    set_lines(p, [(x0 - ext * tx, y0 - ext * ty, x0 + (length + ext) * tx, y0 + (length + ext) * ty,
                   FRICTIONLESS if slip > 0 else FRICTIONAL, 0, slip)])
    p.update(over)
    return p


def film_in_slope_frame(folder: Path, alpha_deg: float):
    """Final nodes of a film run in the incline's frame: along-slope and depth coordinates s, d
    [m] and velocity components u (along the slope), un (normal) [m/s]."""
    import numpy as np

    nodes = read_csv(Path(folder) / "nodes_final.csv")
    x, y = np.array(nodes["x_m"]), np.array(nodes["y_m"])
    vx, vy = np.array(nodes["vx_m_per_s"]), np.array(nodes["vy_m_per_s"])
    a = math.radians(alpha_deg)
    t = np.array([math.cos(a), -math.sin(a)])
    n = np.array([math.sin(a), math.cos(a)])
    return (x * t[0] + y * t[1], x * n[0] + y * n[1], vx * t[0] + vy * t[1], vx * n[0] + vy * n[1])


def hydrostatic_deposit(angle: float, runout: float, area: float, rho: float = 1379.0) -> float:
    """Force [N/m] of a mass of ``area`` [m2] at rest with a level surface in the corner of an
    incline at ``angle`` [deg], a runout of length ``runout`` [m] and a vertical wall:
    R d + d^2 / (2 tan a) = A, F = rho g d^2 / 2 (no spill over the wall)."""
    a2 = 0.5 / math.tan(math.radians(angle))
    d = (-runout + math.sqrt(runout**2 + 4 * a2 * area)) / (2 * a2)
    return rho * 9.81 * d * d / 2


def flume(angle_deg=45.0, travel=1.8, box_length=0.3, box_height=0.1, runout=0.3,
          wall_height=0.3, wall_thickness=0.1, h=0.02, mu=100.0, rho=1379.0, t_end=3.0,
          dt=0.01, bed=FRICTIONAL, runout_bed=FRICTIONAL, wall=FRICTIONAL, bed_slip=0.0,
          **over) -> dict:
    """Flume-like run (paper Sect. 3, dimensions assumed): a block box_length x box_height
    lying on an incline at angle_deg, released from rest; its front travels `travel` along the
    incline to the foot, then a horizontal runout of length `runout` to a vertical wall of
    height wall_height (front face = impacted wall, frictional), a wall top, and a frictionless
    back face with a floor behind it. Line types: `bed` (incline), `runout_bed` (floor in front
    of the wall) and `wall` (impacted face, wall top, floor behind the wall); default all
    frictional (the paper's choice, except the frictionless back of the wall). `bed_slip` > 0:
    Navier slip coefficient beta [Pa s/m] on the incline and runout (both must then be
    FRICTIONLESS: v.n = 0 plus the tangential traction -beta v.t)."""
    a = math.radians(angle_deg)
    tx, ty = math.cos(a), -math.sin(a)
    nx, ny = -ty, tx
    # foot of the incline at the origin, runout along +x, wall front face at x = runout
    fx, fy = -travel * tx, -travel * ty                      # front of the mass (toe)
    bx, by = fx - box_length * tx, fy - box_length * ty      # back of the mass
    mass = [(bx, by), (fx, fy), (fx + box_height * nx, fy + box_height * ny),
            (bx + box_height * nx, by + box_height * ny)]
    top_x, top_y = bx - 0.05 * tx, by - 0.05 * ty            # top end of the incline
    wx, wt, wh = runout, wall_thickness, wall_height
    lines = [
        (top_x + 0.5 * nx, top_y + 0.5 * ny, top_x, top_y, FRICTIONLESS, 0),  # back of the box
        (top_x, top_y, 0.0, 0.0, bed, 0, bed_slip if bed == FRICTIONLESS else 0.0),  # incline
        (0.0, 0.0, wx, 0.0, runout_bed, 0, bed_slip if runout_bed == FRICTIONLESS else 0.0),
        (wx, 0.0, wx, wh, wall, 1),                        # impacted wall (front face)
        (wx, wh, wx + wt, wh, wall, 0),                    # wall top
        (wx + wt, wh, wx + wt, 0.0, FRICTIONLESS, 0),      # back of the wall
        (wx + wt, 0.0, wx + wt + 1.0, 0.0, wall, 0),       # floor behind the wall
    ]
    p = default_params()
    p.update(propMassX=[q[0] for q in mass], propMassY=[q[1] for q in mass], propMeshSize=h,
             propRhoS=rho, propMuS=mu, propRhoF=rho, propMuF=mu, propDt=dt, propTEnd=t_end,
             propSolidDepth=0.5 * wt, propForceWindow=0.05,
             propFrontDirX=tx, propFrontDirY=ty)
    set_lines(p, lines)
    p.update(over)
    return p


def collapsing_column(width=0.5, h=0.05, mu=0.01, rho=1000.0, end_T=3.5, dt=0.01,
                      floor_length=6.0, **over) -> dict:
    """The classic collapse of a liquid column (Martin & Moyce 1952, n^2 = 2): a column
    ``width`` wide and twice as high, released at rest against a frictionless vertical wall on a
    frictionless floor. Runs to the dimensionless time T = t sqrt(2 g / width) = ``end_T``; the
    front position along +x is Z = x / width."""
    p = default_params()
    p.update(propMassX=[0.0, width, width, 0.0], propMassY=[0.0, 0.0, 2 * width, 2 * width],
             propMeshSize=h, propRhoS=rho, propMuS=mu, propRhoF=rho, propMuF=mu, propDt=dt,
             propTEnd=end_T / math.sqrt(2 * 9.81 / width), propSolidDepth=0.2,
             propForceWindow=0.05, propProgressEvery=100)
    set_lines(p, [(0.0, 0.0, floor_length, 0.0, FRICTIONLESS, 0),       # floor
                  (0.0, 4 * width, 0.0, 0.0, FRICTIONLESS, 1)])         # wall behind the column
    p.update(over)
    return p


def column_front(folder: Path, width: float, at_T) -> list[float]:
    """Front positions Z = x / width of a collapsing_column run at dimensionless times T."""
    import numpy as np

    force = read_csv(Path(folder) / "force.csv")
    T = np.array(force["t_s"]) * math.sqrt(2 * 9.81 / width)
    return [float(np.interp(s, T, np.array(force["front_m"]) / width)) for s in at_T]


def energy_history(folder: Path) -> dict[str, "np.ndarray"]:
    """energy.csv of a run as arrays, by the columns' names (``t_s``, ``kinetic_J_per_m``, ...)."""
    return read_table(Path(folder) / "energy.csv")


def sliding_block(angle_deg=20.0, length=0.4, height=0.1, h=0.025, mu=50.0, rho=1000.0,
                  slip=2000.0, t_end=0.6, dt=0.005, **over) -> dict:
    """A block on a long incline with a Navier slip bed (coefficient ``slip`` [Pa s/m]), released
    from rest: it accelerates towards the sliding speed rho g sin(a) height / slip, its energy
    going into the slip of the bed and into viscous shear."""
    a = math.radians(angle_deg)
    tx, ty = math.cos(a), -math.sin(a)
    nx, ny = -ty, tx
    x0, y0 = 0.2 * tx, 0.2 * ty
    mass = [(x0, y0), (x0 + length * tx, y0 + length * ty),
            (x0 + length * tx + height * nx, y0 + length * ty + height * ny),
            (x0 + height * nx, y0 + height * ny)]
    p = default_params()
    p.update(propMassX=[q[0] for q in mass], propMassY=[q[1] for q in mass], propMeshSize=h,
             propRhoS=rho, propMuS=mu, propRhoF=rho, propMuF=mu, propDt=dt, propTEnd=t_end,
             propSolidDepth=0.05, propFrontDirX=tx, propFrontDirY=ty)
    set_lines(p, [(0.5 * nx, 0.5 * ny, 0.0, 0.0, FRICTIONLESS, 0),               # back stop
                  (0.0, 0.0, 5.0 * tx, 5.0 * ty, FRICTIONLESS, 0, slip)])          # slip bed
    p.update(over)
    return p


def deposit_height_ratios(distance, height, shares, runout: float, scale: float) -> "np.ndarray":
    """A deposit's surface against the closed form h = scale sqrt(runout - x) (lengths in m):
    at each share of the runout, the largest ratio over the nodes within 1 cm of that x of a
    node's height to the closed form's at the node's own x (distance: from the wall). The
    largest is the surface node's; taking the closed form at each node's x keeps its slope over
    the window out of the ratio (the window's largest height over the closed form at its centre
    read the closed-form deposit itself up to 1.3 % high, a slump up to 2 %)."""
    import numpy as np

    distance, height = np.asarray(distance), np.asarray(height)
    ratios = []
    for share in shares:
        near = np.abs(distance - share * runout) < 0.01
        closed = scale * np.sqrt(np.maximum(runout - distance[near], 1e-12))
        ratios.append(np.max(height[near] / closed))
    return np.array(ratios)
