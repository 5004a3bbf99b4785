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

import shutil
import time
from dataclasses import replace
import math
from pathlib import Path

from shapely.geometry import LineString, Polygon

from .. import calibration, coupling, freefem, geometry, rheology, tables
from ..case import Case, CaseError, Problem, slope_outline
from ..coupling import BoundaryLine, line_params, wall_load_measures, windowed_wall_pressure
from .base import HandOverError, StageResult, read_result_json

NAME = "propagation"
SCRIPT = "propagation.edp"
REMESH_CODES = {"none": 0, "adapt": 1, "retriangulate": 2, "hybrid": 3, "boundary": 4}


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
            "propPicardMax": int(rheo["max_iterations"])}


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
            raise freefem.FreeFemError(exc.script, 3, f"the flow solver stopped: {raw.get('error')}",
                                       exc.log_path) from None
        raise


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
        return measured(raw), ok, raw.get("stop_reason", "")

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
    values.update(equivalent_viscosity=mu, bingham_calibration=bingham,
                   released_area=float(Polygon(mass).area), **extra)
    warnings = list(raw.get("warnings", [])) + warnings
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
        warnings.append(f"run checks failed: {', '.join(failed)} ({raw.get('stop_reason', '')}); "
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
