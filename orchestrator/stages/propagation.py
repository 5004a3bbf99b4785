"""Stage "propagation": the released mass flows down and hits the wall (``propagation.edp``).

Result figures (units): peak_impact_force and peak_impact_force_windowed [N/m], peak_time,
arrival_time [s], residual_force [N/m], mass_error [-], volume_correction_total [-],
n_remeshings, nodes_inside_max, checks {...}, equivalent_viscosity [Pa s] (and the Bingham
calibration when used), plus every field of result.json. Files: force.csv (t, force, viscous,
contact_length, area, front, dt, ...), pressure_at_peak.csv (height above the wall base [m],
pressure [Pa] at the raw peak), pressure_at_windowed_peak.csv (the same, averaged over the force
window of the windowed peak: the structure's load), wall_pressure.csv (every step in contact),
flow.pvd + flow_*.vtu.
"""
from __future__ import annotations

import time
from pathlib import Path

from shapely.geometry import Polygon

from .. import freefem, rheology
from ..case import Case
from ..coupling import BoundaryLine, line_params, windowed_wall_pressure
from .base import StageResult, read_result_json

NAME = "propagation"
SCRIPT = "propagation.edp"
REMESH_CODES = {"none": 0, "adapt": 1, "retriangulate": 2, "hybrid": 3, "boundary": 4}


def case_lines(case: Case) -> list[BoundaryLine]:
    return [BoundaryLine(l["start"][0], l["start"][1], l["end"][0], l["end"][1],
                         frictional=l["condition"] == "frictional", wall=l["wall"],
                         slip=float(l["slip"]) if l["condition"] == "slip" else 0.0)
            for l in case.section("propagation")["lines"]]


def viscosity(case: Case, mass: list) -> tuple[float, dict]:
    """The (solid) phase's Newtonian viscosity [Pa s] and, if derived, its Bingham calibration."""
    prop = case.section("propagation")
    if prop.get("viscosity") is not None:
        return float(prop["viscosity"]), {}
    b = prop["bingham"]
    pressure = b.get("mean_pressure")
    if pressure is None:
        thickness = Polygon(mass).area / b["mass_length"]
        pressure = rheology.mean_pressure_of_layer(prop["density"], thickness, prop["gravity"])
    rate = rheology.design_shear_rate(b["path_length"], b["mass_length"], b["arrival_time"])
    cal = rheology.equivalent_viscosity(b["viscosity"], b["friction_angle"], b["cohesion"],
                                        pressure, rate)
    return cal.equivalent_viscosity, {"design_shear_rate": cal.design_shear_rate,
                                      "yield_stress": cal.yield_stress,
                                      "mean_pressure": cal.mean_pressure}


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
        "propSolidDepth": float(prop["solid_depth"]), "propSnapTol": 0.05,
        "propPenalty": 1.0e6, "propRemeshMode": REMESH_CODES[prop["remesh"]], "propMinQual": 0.3,
        "propMaxStretch": 2.0, "propAlpha": 1.5, "propAlphaMode": 1, "propMergeTol": 0.3,
        "propVolumeCorrection": bool(prop["volume_correction"]),
        "propAreaPredictor": bool(prop["area_predictor"]),
        "propCorrMaxTotal": float(prop["correction_limit"]),
        "propWallTimeLimit": 0.9 * float(case.section("run")["time_limit"]),
        "propForceWindow": float(prop["force_window"]),
        "propFrontDirX": 1.0, "propFrontDirY": 0.0,
        "propVtkEvery": int(prop["snapshots"]), "propProgressEvery": 50,
    }
    params.update(line_params(lines))
    return params


def run(case: Case, folder: Path, progress=None, mass: list | None = None,
        lines: list[BoundaryLine] | None = None) -> StageResult:
    """Run alone (mass and lines from the case) or coupled (given ``mass`` and ``lines``)."""
    folder.mkdir(parents=True, exist_ok=True)
    mass = mass or case.section("propagation")["mass"]
    lines = lines or case_lines(case)
    t0 = time.monotonic()
    mu, calibration = viscosity(case, mass)
    params = propagation_params(case, mass, lines, mu)
    for stale in ("pressure_at_windowed_peak.csv", "wall_pressure.csv"):
        (folder / stale).unlink(missing_ok=True)  # a rerun must not hand on an older run's load
    freefem.write_params(folder / "params.idp", params, header=f"stage propagation of case {case.name}")
    t_prep = time.monotonic() - t0
    try:
        run_info = freefem.run_script(SCRIPT, folder, timeout=case.section("run")["time_limit"],
                                      override_dirs=[case.folder], progress=progress)
    except freefem.FreeFemError as exc:
        # Return code 3: the solver stopped itself and wrote its diagnosis into result.json.
        if exc.returncode == 3 and (folder / "result.json").is_file():
            raw = read_result_json(folder)
            raise freefem.FreeFemError(exc.script, 3, f"the flow solver stopped: {raw.get('error')}",
                                       exc.log_path) from None
        raise
    raw = read_result_json(folder)
    figures = dict(raw)
    figures.update(equivalent_viscosity=mu, bingham_calibration=calibration,
                   released_area=float(Polygon(mass).area))
    warnings = list(raw.get("warnings", []))
    files = {"force": "force.csv", "pressure_at_peak": "pressure_at_peak.csv",
             "fields": "flow.pvd", "log": "freefem.log", "script": str(run_info.script_source)}
    if raw.get("arrival_time", -1) >= 0 and (folder / "wall_pressure.csv").is_file():
        heights, pressures = windowed_wall_pressure(
            folder / "wall_pressure.csv", raw["peak_windowed_time"],
            float(case.section("propagation")["force_window"]))
        with open(folder / "pressure_at_windowed_peak.csv", "w") as out:
            out.write("height,pressure\n")
            out.writelines(f"{h:.10g},{p:.10g}\n" for h, p in zip(heights, pressures))
        files["pressure_at_windowed_peak"] = "pressure_at_windowed_peak.csv"
    checks = raw.get("checks", {})
    if checks and not checks.get("ok", False):
        failed = [k for k, v in checks.items() if k != "ok" and not v]
        warnings.append(f"run checks failed: {', '.join(failed)} ({raw.get('stop_reason', '')}); "
                        "try a smaller propagation.time_step or move_fraction, or a finer mesh")
    return StageResult(NAME, folder, figures,
                       timings={"prepare": t_prep, "freefem": run_info.elapsed},
                       files=files, warnings=warnings)
