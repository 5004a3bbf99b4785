"""One small run per stage whose whole fields tests/test_field_regression.py compares with the
committed files in tests/data/fields/ (`python tools/record-fields.py` records them again).

Each case: a builder that runs the stage's script in a folder and returns its .vtu file, and
per field an absolute tolerance (in the field's SI unit) and a relative one. The scalars of a
run are checked elsewhere against closed forms; these catch a change anywhere in a field (a
boundary condition, a material point, a transfer) that the scalars average away.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

import propagation_flume as flume_bench  # noqa: E402
import seepage_fixtures  # noqa: E402
import slope_fixtures  # noqa: E402
import structure_fixtures  # noqa: E402
from propagation_fixtures import run_propagation  # noqa: E402

EXPECTED_DIR = ROOT / "tests" / "data" / "fields"


@dataclass(frozen=True)
class FieldCase:
    run: Callable[[Path], Path]        # runs the stage in the folder, returns its .vtu
    tolerances: dict[str, tuple[float, float]]   # field -> (absolute [SI], relative)
    point_tolerance: float = 1e-9      # m: the mesh's vertices (they move in a flow)


def _seepage(folder: Path) -> Path:
    """Dupuit dam 10 m x 6 m, heads 5 and 1 m, 1 m mesh (the study test's dam)."""
    seepage_fixtures.rectangular_dam(folder, 10.0, 6.0, 5.0, 1.0, 1e-5, 1.0)
    return folder / "dam_1" / "seepage.vtu"


def _slope(folder: Path) -> Path:
    """The 10 m Mohr-Coulomb slope of the solver tests (c' 5 kPa, phi' 22 deg) at its gravity
    step, table 4 m below the crest: the converged state."""
    soil = slope_fixtures.soil_layer(young=2e7, poisson=0.3, density=2000.0, density_sat=2100.0,
                                     cohesion=5.0e3, friction=22.0)
    params = slope_fixtures.slope_params([soil], slopeMode=0, slopePoreMode=0,
                                         slopeWaterDepthStart=4.0, slopeMaxSteps=1)
    result = slope_fixtures.run_slope(folder, lambda p: slope_fixtures.slope_mesh(p, h=3.0),
                                      params, timeout=300)
    return Path(result["_workdir"]) / "slope_converged.vtu"


def _propagation(folder: Path) -> Path:
    """The 65 deg flume's first 0.05 s (its block sliding, before any remesh)."""
    run_propagation(folder, flume_bench.flume_case(65.0, t_end=0.05))
    return max(folder.glob("flow_*.vtu"))


def _structure(folder: Path) -> Path:
    """Cantilever wall 3 m x 0.3 m, von Mises 3.5 MPa, uniform pressure past first yield."""
    sf = structure_fixtures
    folder.mkdir(parents=True, exist_ok=True)
    g = sf.cantilever_wall(folder / "mesh.msh", height=3.0, t=0.3, lc=0.075)
    q = 60e3
    p = sf.params(g["regions"], [sf.material(1, E=30e9, nu=0.2, sy=3.5e6, thickness=1.0)],
                  structPlaneMode=0, structFixedLabels=[g["base"]], structImpactLabel=g["face"],
                  structImpactY=[-1.0, 4.0], structImpactP=[q, q], structCtrlX=g["ctrl"][0], structCtrlY=g["ctrl"][1],
                  structDispMax=0.05, structNSteps=4, structPeakForce=q * 3.0)
    sf.run_structure(folder, p)
    return folder / "structure_final.vtu"


# Tolerances: round-off of the same build is nil; these allow a change of solver ordering or
# compiler (1e-6 relative) and stay far below what any change of the physics moves.
CASES: dict[str, FieldCase] = {
    "seepage": FieldCase(_seepage, {"head": (1e-7, 1e-6), "pore_pressure": (1e-3, 1e-6),
                                    "seepage_face": (0.0, 0.0)}),
    "slope": FieldCase(_slope, {"displacement": (1e-9, 1e-6), "pore_pressure": (1e-3, 1e-6),
                                "plastic_strain": (1e-10, 1e-6)}),
    "propagation": FieldCase(_propagation, {"velocity": (1e-9, 1e-6), "pressure": (1e-4, 1e-6),
                                            "line": (0.0, 0.0)}),
    "structure": FieldCase(_structure, {"displacement": (1e-10, 1e-6), "von_mises": (1.0, 1e-6),
                                        "eq_plastic_strain": (1e-10, 1e-6),
                                        "yielded": (0.0, 0.0)}),
}
