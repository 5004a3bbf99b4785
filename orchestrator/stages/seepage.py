"""Stage "seepage": steady Darcy flow in the slope model for a water table at a chosen depth.

Prepares the run folder (mesh of the layers, params.idp), runs ``seepage.edp`` and reads its
``result.json``. Result values (units): discharge_in, discharge_out [m2/s per m width],
discharge_balance [-] (relative mismatch), iterations, converged, phreatic_x/y [m], table_left,
table_right [m], n_nodes, n_triangles, mesh_size [m].
"""
from __future__ import annotations

import time
from pathlib import Path

from .. import freefem
from ..case import Case
from ..slope_model import mesh_slope, seepage_params
from .base import StageResult, read_result_json

NAME = "seepage"
SCRIPT = "seepage.edp"


def run(case: Case, folder: Path, progress=None) -> StageResult:
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    info = mesh_slope(case, folder)
    t_mesh = time.monotonic() - t0
    params = seepage_params(case)
    freefem.write_params(folder / "params.idp", params, header=f"stage seepage of case {case.name}")
    run_info = freefem.run_script(SCRIPT, folder, timeout=case.section("run")["time_limit"],
                                  override_dirs=case.script_dirs, progress=progress)
    raw = read_result_json(folder)
    flow = max(raw["discharge_in"] or 0.0, raw["discharge_out"] or 0.0)
    balance = abs((raw["discharge_in"] or 0.0) - (raw["discharge_out"] or 0.0)) / flow if flow > 0 else 0.0
    values = dict(raw)
    values.update(discharge_balance=balance, mesh_size=case.section("slope")["mesh_size"],
                   mesh_min_edge=info.min_size, mesh_max_edge=info.max_size)
    warnings = []
    if not raw["converged"]:
        warnings.append(f"seepage did not converge in {raw['iterations']} iterations (head step "
                        f"{raw['residual']:.2g}); raise seepage.max_iterations or seepage.transition")
    return StageResult(NAME, folder, values,
                       timings={"mesh": t_mesh, "freefem": run_info.elapsed,
                                "solve": raw.get("solve_time", 0.0)},
                       files={"fields": "seepage.vtu", "mesh": "mesh.msh", "log": "freefem.log",
                              "script": str(run_info.script_source)},
                       warnings=warnings)
