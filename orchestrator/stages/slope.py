"""Stage "slope": Mohr-Coulomb slope under a rising water table (or strength reduction), and
the triggered mass.

Runs ``slope.edp`` on the slope mesh, then builds the triggered mass from its
``displacement_jump.csv``: the convex hull of the nodes whose jump between the last converged
and the first diverged step exceeds the threshold, clipped to the soil. Result values (units):
analysis_mode, failed, critical_water_depth [m] (bracket *_converged / *_diverged) or
factor_of_safety [-] (bracket), triggered_area [m2 per m], triggered_polygon [[x, y], ...] [m],
ground_surface_part / failure_surface [polylines, m], jump_threshold_used [m],
area_sensitivity {relative threshold: area [m2 per m]}, per-step arrays from result.json,
adapt_history [one record per analysis: pass, band_size / band_width [m], n_triangles, the
critical depth or factor of safety and its bracket, triggered_area, time [s]].

With ``slope.adapt_passes`` = k the analysis runs k more times, each on a mesh refined within
``adapt_width`` of the failure surface found by the run before (element size ``adapt_size``,
growing by 0.5 m per m beyond the band): local refinement along the failure zone.
"""
from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np

from .. import freefem, geometry, meshing
from ..case import Case, slope_outline, table_levels
from ..slope_model import mesh_slope, seepage_params
from .base import StageResult, read_result_json

NAME = "slope"
SCRIPT = "slope.edp"
MODES = {"water_rise": 0, "strength_reduction": 1}
INITIAL = {"gravity": 0, "k0": 1}
REFERENCE_PERCENTILE = 99.0  # relative thresholds refer to this percentile of the nodal jumps
LINK_ELEMENTS = 3.0          # element sizes (slope.mesh_size) linking the nodes of one mechanism


def water_rise_start(case: Case) -> dict:
    """Where the water rise (and the strength reduction's table) starts: table_depth below the
    ground at both sides, or the seepage's own table_left/right when given, raised equally;
    the search's depth is then the smaller of their depths below the ground [m]."""
    seep = case.section("seepage")
    if not seep["groundwater"]:
        # dry: the prescribed pore pressure (slopePoreMode 1) with a factor 0, no seepage solve
        return {"slopeTableGiven": False, "slopeWaterDepthStart": float(seep["table_depth"]),
                "slopePoreMode": 1, "slopePoreFactor": 0.0}
    if seep.get("table_left") is None and seep.get("table_right") is None:
        return {"slopeTableGiven": False, "slopeWaterDepthStart": float(seep["table_depth"])}
    outline = slope_outline(case.data)
    xmin, _, xmax, _ = outline.bounds
    left, right = table_levels(case.data)
    depth = min(geometry.surface_elevation_at(outline, xmin) - left,
                geometry.surface_elevation_at(outline, xmax) - right)
    return {"slopeTableGiven": True, "slopeWaterDepthStart": float(max(depth, 0.0))}


def slope_params(case: Case) -> dict:
    """The parameters slope.edp reads (see its header), seepage's included."""
    slope = case.section("slope")
    layers = slope["layers"]
    outline = slope_outline(case.data)
    height = outline.bounds[3] - outline.bounds[1]
    params = seepage_params(case)
    params.update({
        "soilModel": [0 if layer["model"] == "elastic" else 1 for layer in layers],
        "soilYoung": [float(layer["young_modulus"]) for layer in layers],
        "soilPoisson": [float(layer["poisson_ratio"]) for layer in layers],
        "soilDensity": [float(layer["density"]) for layer in layers],
        "soilDensitySat": [float(layer.get("density_saturated") or layer["density"])
                           for layer in layers],
        "soilCohesion": [float(layer["cohesion"]) for layer in layers],
        "soilFriction": [float(layer["friction_angle"]) for layer in layers],
        "soilDilation": [float(layer["dilation_angle"]) for layer in layers],
        "soilK0": [float(layer["k0"]) for layer in layers],
        "slopeMode": MODES[slope["analysis"]],
        "slopeInitialStress": INITIAL[slope["initial_stress"]],
        "slopeGravitySteps": int(slope["gravity_steps"]),
        "slopeGravityAngle": 0.0,
        "slopePeriodic": False,
        "slopePoreMode": 0,
        "slopePoreFactor": 1.0,
        **water_rise_start(case),
        "slopeWaterDepthStep": float(slope["water_rise_step"]),
        "slopeWaterDepthTol": float(slope["water_rise_tolerance"]),
        "slopeSrfStart": float(slope["srf_start"]),
        "slopeSrfStep": float(slope["srf_step"]),
        "slopeSrfMax": float(slope["srf_max"]),
        "slopeSrfTol": float(slope["srf_tolerance"]),
        "slopeTolForce": float(slope["tolerance"]),
        "slopeTolDisp": float(slope["displacement_tolerance"]),
        "slopeMaxIter": int(slope["max_iterations"]),
        "slopeDivergeDisp": float(slope["diverge_displacement"] or height),
        "slopeLineSearch": int(slope["line_search"]),
        "slopeYieldTol": 1.0e-10,
        "slopeApexStiffness": 1.0e-3,
        # the compiled stress update (plugins/slidepm_slope.cpp); 0 runs lib/mohr_coulomb.idp's
        # vectorised macro, the reference it is tested against
        "slopeStressKernel": 1,
        "slopeTangentKernel": 1,   # the compiled Newton matrix; 0: the varf it is the twin of
        # the Newton matrix factorised with MUMPS's analysis kept (plugins/slidepm_mumps.cpp,
        # decision 0009); 0: FreeFEM's MUMPS solver
        "slopeKeptAnalysis": 1,
        "slopeMaxSteps": int(slope["max_steps"]),
        "slopeFootingDisp": 0.0,
        "slopeFootingSteps": 1,
        "slopeFootingRough": False,
        "slopeWriteQuadrature": False,
    })
    return params


def read_jump(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """Node coordinates (n x 2, m) and displacement-jump magnitudes (n, m)."""
    data = np.loadtxt(folder / "displacement_jump.csv", delimiter=",", skiprows=1, ndmin=2)
    return data[:, :2], data[:, 4]


def triggered_values(case: Case, points: np.ndarray, jump: np.ndarray) -> dict:
    """The triggered mass at the case's threshold, and its area at the sensitivity thresholds."""
    slope = case.section("slope")
    outline = slope_outline(case.data)
    ground = geometry.ground_surface(outline)
    # Reference jump: the 99th percentile, not the maximum, which a diverged iterate can blow up
    # at a handful of surface nodes (the hull of those alone is a sliver).
    jmax = float(np.percentile(jump, REFERENCE_PERCENTILE)) if len(jump) else 0.0
    threshold = slope["jump_threshold"] * (jmax if slope["jump_threshold_mode"] == "relative" else 1.0)
    # the mass is the largest group of jumping nodes within LINK_ELEMENTS elements of each other
    # (a node thrown far from it by a diverged iterate would stretch the hull)
    link = LINK_ELEMENTS * float(slope["mesh_size"])
    mass = geometry.triggered_mass(points, jump, threshold, outline, ground, link)
    sensitivity = {}
    for rel in slope["sensitivity_thresholds"]:
        m = geometry.triggered_mass(points, jump, rel * jmax, outline, ground, link)
        sensitivity[f"{rel:g}"] = m.area if m else 0.0
    out = {"jump_threshold_used": threshold, "area_sensitivity": sensitivity,
           "jump_reference": jmax, "jump_max": float(jump.max()) if len(jump) else 0.0}
    if mass is None:
        out.update(triggered_area=0.0, triggered_polygon=[], ground_surface_part=[],
                   failure_surface=[], triggered_nodes=0)
    else:
        out.update(triggered_area=mass.area,
                   triggered_polygon=[[float(x), float(y)] for x, y in mass.polygon.exterior.coords],
                   ground_surface_part=geometry.polyline_coordinates(mass.ground_part),
                   failure_surface=geometry.polyline_coordinates(mass.failure_surface),
                   triggered_nodes=mass.n_nodes)
    return out


def stalled_steps_warning(raw: dict, slope_keys: dict) -> list[str]:
    """Warnings on stalled Newton iterations (issue 20: at the default tolerance on fine
    meshes). slope.edp accepts a step as converged when it reached the iteration cap with the
    displacement standing still and the residual below 1e-3 (``step_stalled``): named, so the
    user can confirm at a tighter setting. A step that counted as failed but used every
    iteration while its displacement increment stayed small (below a hundredth of
    slope.diverge_displacement) and its residual moderate (below 1e-2) is named too: such a
    'failure' is a tolerance problem, and the bound it sets may be wrong."""
    cap = raw.get("max_iterations")
    limit = 0.01 * float(slope_keys["diverge_displacement"])
    stalled = []
    for value, ok, iterations, increment, residual in zip(
            raw.get("step_value") or [], raw.get("step_converged") or [],
            raw.get("step_iterations") or [], raw.get("step_max_displacement_increment") or [],
            raw.get("step_residual") or []):
        if ok or cap is None or abs(iterations) < cap or increment is None or residual is None:
            continue
        if increment < limit and residual < 1e-2:
            stalled.append(f"{value:g} ({iterations} iterations, increment {increment:.2g} m, "
                           f"residual {residual:.2g})")
    out = []
    accepted = [f"{value:g} (residual {residual:.2g})" for value, flag, residual in zip(
        raw.get("step_value") or [], raw.get("step_stalled") or [], raw.get("step_residual") or [])
        if flag]
    if accepted:
        out.append(f"{len(accepted)} step(s) reached the iteration cap with the displacement "
                   f"standing still and the residual cycling below 1e-3, and were taken as "
                   f"converged (a stalled Newton iteration, not a mechanism): "
                   f"{'; '.join(accepted[:3])}. To confirm, rerun with slope.tolerance = 1e-4 "
                   "and slope.gravity_steps = 10 and compare")
    if stalled:
        out.append(f"{len(stalled)} step(s) counted as failed look like a stalled Newton "
                   f"iteration, not a mechanism: {'; '.join(stalled[:3])}. The factor of safety "
                   "or critical level may be wrong: rerun with slope.tolerance = 1e-4 and "
                   "slope.gravity_steps = 10 and compare")
    return out


def _analyse(case: Case, folder: Path, progress, bands=()) -> tuple[dict, list[str], dict]:
    """One analysis in ``folder``: mesh, params, slope.edp, triggered mass."""
    t0 = time.monotonic()
    mesh_slope(case, folder, bands)
    t_mesh = time.monotonic() - t0
    freefem.write_params(folder / "params.idp", slope_params(case),
                         header=f"stage slope of case {case.name}")
    run_info = freefem.run_script(SCRIPT, folder, timeout=case.section("run")["time_limit"],
                                  override_dirs=case.script_dirs, progress=progress)
    raw = read_result_json(folder)
    t1 = time.monotonic()
    values = dict(raw)
    warnings = stalled_steps_warning(raw, case.section("slope"))
    if raw.get("failed") and (folder / "displacement_jump.csv").is_file():
        values.update(triggered_values(case, *read_jump(folder)))
        if not raw.get("initial_state_converged", True):
            warnings.append("the slope already fails at the starting water table (or under its "
                            "own weight): the mechanism is that of the initial state; start from "
                            "a deeper table (seepage.table_depth) to find the critical level")
        if values["triggered_area"] <= 0:
            warnings.append("the slope failed but no triggered mass was found at the threshold; "
                            "lower slope.jump_threshold")
    else:
        values.update(triggered_area=0.0, triggered_polygon=[], ground_surface_part=[],
                       failure_surface=[])
        if not raw.get("initial_state_converged", True):
            warnings.append("the initial state (gravity, starting water table) did not converge: "
                            "the slope is unstable from the start; lower the water table "
                            "(seepage.table_depth) or check the strengths")
        elif raw.get("reached_surface_without_failure"):
            warnings.append("the slope did not fail with the water table at the surface")
        elif raw.get("reached_max_factor_without_failure"):
            warnings.append("no failure up to slope.srf_max; raise it")
    return values, warnings, {"mesh": t_mesh, "freefem": run_info.elapsed,
                               "triggered_mass": time.monotonic() - t1,
                               "script": str(run_info.script_source)}


def _pass_record(index: int, values: dict, timings: dict, bands) -> dict:
    """What one analysis found (the adaptive passes' history)."""
    keys = ("n_triangles", "critical_water_depth_converged", "critical_water_depth_diverged",
            "critical_water_depth", "factor_of_safety_converged", "factor_of_safety_diverged",
            "factor_of_safety", "triggered_area")
    record = {"pass": index, "band_size": bands[0].size if bands else None,
              "band_width": bands[0].width if bands else None}
    record.update({k: values[k] for k in keys if k in values})
    record["time"] = timings["mesh"] + timings["freefem"] + timings["triggered_mass"]
    return record


def run(case: Case, folder: Path, progress=None) -> StageResult:
    """The analysis on the case's mesh, then ``adapt_passes`` more, each on a mesh refined
    along the failure surface of the one before; the folder holds the last, ``pass-<k>/`` the
    earlier ones."""
    folder.mkdir(parents=True, exist_ok=True)
    slope = case.section("slope")
    size = slope["adapt_size"] or slope["mesh_size"] / 4
    width = slope["adapt_width"] or 2 * slope["mesh_size"]
    bands: tuple[meshing.RefineBand, ...] = ()
    history, warnings, totals = [], [], {"mesh": 0.0, "freefem": 0.0, "triggered_mass": 0.0}
    for index in range(slope["adapt_passes"] + 1):
        if index > 0:
            keep = folder / f"pass-{index - 1}"
            shutil.rmtree(keep, ignore_errors=True)
            keep.mkdir()
            for item in folder.iterdir():
                if item.is_file():   # moved, so that no file of it stands for the next pass
                    shutil.move(item, keep / item.name)
            if (folder / "lib").is_dir():   # what its rerun.sh loads and includes
                shutil.copytree(folder / "lib", keep / "lib")
        values, pass_warnings, timings = _analyse(case, folder, progress, bands)
        script = timings.pop("script")
        for key in totals:
            totals[key] += timings[key]
        history.append(_pass_record(index, values, timings, bands))
        if index == slope["adapt_passes"]:
            warnings += pass_warnings
            break
        surface = [part for part in values.get("failure_surface") or [] if len(part) >= 2]
        if not surface:
            warnings += pass_warnings
            warnings.append(f"adaptive pass {index + 1} of {slope['adapt_passes']} not run: "
                            "the analysis before it found no failure surface to refine along")
            break
        bands = tuple(meshing.RefineBand(tuple(tuple(map(float, p)) for p in part), size, width)
                      for part in surface)
    values["adapt_history"] = history
    return StageResult(NAME, folder, values, timings=totals,
                       files={"converged": "slope_converged.vtu", "diverged": "slope_diverged.vtu",
                              "jump": "displacement_jump.csv", "mesh": "mesh.msh",
                              "log": "freefem.log", "script": script},
                       warnings=warnings)
