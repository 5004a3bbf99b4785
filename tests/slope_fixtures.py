"""Meshes, parameters and a runner for the slope-solver tests (freefem_scripts/slope.edp).

Meshes are built with the gmsh Python API directly and written as MSH 2.2 with the slope-stage
labels: Physical Surface tag = layer index + 1; Physical Curves 1 ground surface, 2 base,
3 left side, 4 right side, 5 footing (strip-footing verification only).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from orchestrator import freefem
from orchestrator.tables import bare_name

GROUND, BASE, LEFT, RIGHT, FOOTING = 1, 2, 3, 4, 5


# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------
def soil_layer(*, young=2.0e7, poisson=0.3, density=2000.0, density_sat=None, cohesion=5.0e3,
               friction=30.0, dilation=None, k0=0.0, model=1) -> dict:
    """One layer (SI units, angles in degrees). dilation None = associated (psi = phi)."""
    return dict(model=model, young=young, poisson=poisson, density=density,
                density_sat=density if density_sat is None else density_sat,
                cohesion=cohesion, friction=friction,
                dilation=friction if dilation is None else dilation, k0=k0)


def slope_params(layers: Iterable[Mapping], **overrides) -> dict:
    """Every parameter slope.edp (and lib/seepage.idp) reads, with test defaults."""
    layers = list(layers)
    p = {
        "gravity": 9.81,
        "waterDensity": 1000.0,
        "soilModel": [int(l["model"]) for l in layers],
        "soilYoung": [float(l["young"]) for l in layers],
        "soilPoisson": [float(l["poisson"]) for l in layers],
        "soilDensity": [float(l["density"]) for l in layers],
        "soilDensitySat": [float(l["density_sat"]) for l in layers],
        "soilCohesion": [float(l["cohesion"]) for l in layers],
        "soilFriction": [float(l["friction"]) for l in layers],
        "soilDilation": [float(l["dilation"]) for l in layers],
        "soilK0": [float(l["k0"]) for l in layers],
        "slopeMode": 0,
        "slopeInitialStress": 0,
        "slopeGravitySteps": 1,
        "slopeGravityAngle": 0.0,
        "slopePeriodic": False,
        "slopePoreMode": 1,
        "slopePoreFactor": 1.0,
        "slopeWaterDepthStart": 1.0e3,
        "slopeTableGiven": False,
        "slopeWaterDepthStep": 1.0,
        "slopeWaterDepthTol": 0.05,
        "slopeSrfStart": 1.0,
        "slopeSrfStep": 0.1,
        "slopeSrfMax": 5.0,
        "slopeSrfTol": 0.005,
        "slopeTolForce": 1.0e-6,
        "slopeTolDisp": 0.0,
        "slopeMaxIter": 60,
        "slopeDivergeDisp": 10.0,
        "slopeLineSearch": 4,
        "slopeYieldTol": 1.0e-10,
        "slopeApexStiffness": 0.0,
        "slopeStressKernel": 1,
        "slopeTangentKernel": 1,
        "slopeKeptAnalysis": 1,
        "slopeMaxSteps": 200,
        "slopeFootingDisp": 0.0,
        "slopeFootingSteps": 1,
        "slopeFootingRough": False,
        "slopeWriteQuadrature": False,
        "seepConductivity": [1.0e-5 for _ in layers],
        "seepKrMin": 1.0e-3,
        "seepTransition": 0.5,
        "seepRecharge": 0.0,
        "seepMaxIter": 60,
        "seepTol": 1.0e-6,
        "seepExternalWater": False,
        "seepExternalLevel": 0.0,  # m, read only with seepExternalWater
        "seepTableLeft": 0.0,      # m, read only with slopeTableGiven
        "seepTableRight": 0.0,
    }
    unknown = set(overrides) - set(p)
    if unknown:
        raise KeyError(f"unknown slope parameters {sorted(unknown)}")
    p.update(overrides)
    return p


# ---------------------------------------------------------------------------------------------
# meshes
# ---------------------------------------------------------------------------------------------
def _gmsh():
    import gmsh

    # A fresh session for every mesh: gmsh options (mesh size sources, fields) persist
    # across gmsh.clear() and would leak from one builder into the next.
    if gmsh.isInitialized():
        gmsh.finalize()
    gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("slope")
    return gmsh


def _finish(gmsh, path: Path, order_physical: Iterable[tuple[int, list[int], int]]) -> Path:
    for dim, tags, phys in order_physical:
        gmsh.model.addPhysicalGroup(dim, tags, phys)
    gmsh.model.mesh.generate(2)
    gmsh.option.setNumber("Mesh.MshFileVersion", 2.2)
    gmsh.option.setNumber("Mesh.SaveAll", 0)
    gmsh.write(str(path))
    gmsh.finalize()
    return Path(path)


def rectangle_mesh(path: Path, width: float, height: float, nx: int, ny: int,
                   structured: bool = True) -> Path:
    """Rectangle [0, width] x [0, height], one layer; bottom 2, right 4, top 1, left 3."""
    gmsh = _gmsh()
    geo = gmsh.model.geo
    pts = [geo.addPoint(0, 0, 0), geo.addPoint(width, 0, 0), geo.addPoint(width, height, 0),
           geo.addPoint(0, height, 0)]
    lines = [geo.addLine(pts[i], pts[(i + 1) % 4]) for i in range(4)]
    loop = geo.addCurveLoop(lines)
    surf = geo.addPlaneSurface([loop])
    geo.synchronize()
    if structured:
        for ln, n in zip(lines, (nx, ny, nx, ny)):
            gmsh.model.mesh.setTransfiniteCurve(ln, n + 1)
        gmsh.model.mesh.setTransfiniteSurface(surf, "Alternate")
    else:
        for ln, n in zip((lines[1], lines[3]), (ny, ny)):
            gmsh.model.mesh.setTransfiniteCurve(ln, n + 1)
        gmsh.option.setNumber("Mesh.MeshSizeMax", max(width / nx, height / ny))
    return _finish(gmsh, path, [(1, [lines[0]], BASE), (1, [lines[1]], RIGHT),
                                (1, [lines[2]], GROUND), (1, [lines[3]], LEFT),
                                (2, [surf], 1)])


def footing_mesh(path: Path, half_width: float, width: float, depth: float, h_fine: float,
                 h_coarse: float) -> Path:
    """Half model of a strip footing: soil [0, width] x [-depth, 0], footing on [0, half_width]
    of the top (curve 5), symmetry axis x = 0 (curve 3), refined to h_fine at the footing edge."""
    gmsh = _gmsh()
    geo = gmsh.model.geo
    p0 = geo.addPoint(0, -depth, 0)
    p1 = geo.addPoint(width, -depth, 0)
    p2 = geo.addPoint(width, 0, 0)
    p3 = geo.addPoint(half_width, 0, 0)
    p4 = geo.addPoint(0, 0, 0)
    base = geo.addLine(p0, p1)
    right = geo.addLine(p1, p2)
    ground = geo.addLine(p2, p3)
    foot = geo.addLine(p3, p4)
    left = geo.addLine(p4, p0)
    loop = geo.addCurveLoop([base, right, ground, foot, left])
    surf = geo.addPlaneSurface([loop])
    geo.synchronize()
    f_dist = gmsh.model.mesh.field.add("Distance")
    gmsh.model.mesh.field.setNumbers(f_dist, "PointsList", [p3])
    gmsh.model.mesh.field.setNumbers(f_dist, "CurvesList", [foot])
    gmsh.model.mesh.field.setNumber(f_dist, "Sampling", 200)
    f_thr = gmsh.model.mesh.field.add("Threshold")
    gmsh.model.mesh.field.setNumber(f_thr, "InField", f_dist)
    gmsh.model.mesh.field.setNumber(f_thr, "SizeMin", h_fine)
    gmsh.model.mesh.field.setNumber(f_thr, "SizeMax", h_coarse)
    gmsh.model.mesh.field.setNumber(f_thr, "DistMin", 0.05 * half_width)
    gmsh.model.mesh.field.setNumber(f_thr, "DistMax", 2.5 * half_width)
    gmsh.model.mesh.field.setAsBackgroundMesh(f_thr)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    return _finish(gmsh, path, [(1, [base], BASE), (1, [right], RIGHT), (1, [ground], GROUND),
                                (1, [foot], FOOTING), (1, [left], LEFT), (2, [surf], 1)])


def slope_mesh(path: Path, *, height: float = 10.0, angle: float = 26.57, crest: float = 20.0,
               toe: float = 20.0, base_depth: float = 10.0, h: float = 1.5,
               layer_depth: float | None = None) -> Path:
    """A simple slope rising to the right: flat toe ground at y = 0 for `toe` m from x = 0,
    slope of `angle` deg up to the crest at y = height, then `crest` m of flat ground; base at
    y = -base_depth; target element size h. One layer (region 1); with layer_depth a horizontal
    interface at y = -layer_depth splits region 1 (above) from region 2 (below)."""
    gmsh = _gmsh()
    geo = gmsh.model.geo
    run = height / math.tan(math.radians(angle))
    xl, xt, xc, xr = 0.0, toe, toe + run, toe + run + crest
    yb = -base_depth
    if layer_depth is None:
        pts = [geo.addPoint(xl, yb, 0, h), geo.addPoint(xr, yb, 0, h),
               geo.addPoint(xr, height, 0, h), geo.addPoint(xc, height, 0, h),
               geo.addPoint(xt, 0, 0, h), geo.addPoint(xl, 0, 0, h)]
        base = geo.addLine(pts[0], pts[1])
        right = geo.addLine(pts[1], pts[2])
        g1 = geo.addLine(pts[2], pts[3])
        g2 = geo.addLine(pts[3], pts[4])
        g3 = geo.addLine(pts[4], pts[5])
        left = geo.addLine(pts[5], pts[0])
        loop = geo.addCurveLoop([base, right, g1, g2, g3, left])
        surf = geo.addPlaneSurface([loop])
        geo.synchronize()
        return _finish(gmsh, path, [(1, [base], BASE), (1, [right], RIGHT),
                                    (1, [g1, g2, g3], GROUND), (1, [left], LEFT),
                                    (2, [surf], 1)])
    yi = -layer_depth
    pb0, pb1 = geo.addPoint(xl, yb, 0, h), geo.addPoint(xr, yb, 0, h)
    pi1, pi0 = geo.addPoint(xr, yi, 0, h), geo.addPoint(xl, yi, 0, h)
    pr, pc = geo.addPoint(xr, height, 0, h), geo.addPoint(xc, height, 0, h)
    pt, pl = geo.addPoint(xt, 0, 0, h), geo.addPoint(xl, 0, 0, h)
    base = geo.addLine(pb0, pb1)
    right2 = geo.addLine(pb1, pi1)
    inter = geo.addLine(pi1, pi0)
    left2 = geo.addLine(pi0, pb0)
    right1 = geo.addLine(pi1, pr)
    g1 = geo.addLine(pr, pc)
    g2 = geo.addLine(pc, pt)
    g3 = geo.addLine(pt, pl)
    left1 = geo.addLine(pl, pi0)
    s2 = geo.addPlaneSurface([geo.addCurveLoop([base, right2, inter, left2])])
    s1 = geo.addPlaneSurface([geo.addCurveLoop([-inter, right1, g1, g2, g3, left1])])
    geo.synchronize()
    return _finish(gmsh, path, [(1, [base], BASE), (1, [right1, right2], RIGHT),
                                (1, [g1, g2, g3], GROUND), (1, [left1, left2], LEFT),
                                (2, [s1], 1), (2, [s2], 2)])


# ---------------------------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------------------------
def run_slope(workdir: Path, mesh_builder, params: Mapping, timeout: float = 120.0) -> dict:
    """Build the mesh (mesh_builder(path)), write params.idp, run slope.edp; return result.json
    as a dict with the run's wall time under "_wall_time" and the folder under "_workdir"."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    mesh_builder(workdir / "mesh.msh")
    freefem.write_params(workdir / "params.idp", params, header="slope solver test")
    info = freefem.run_script("slope.edp", workdir, timeout=timeout)
    result = json.loads((workdir / "result.json").read_text())
    result["_wall_time"] = info.elapsed
    result["_workdir"] = str(workdir)
    return result


def read_quadrature(workdir: Path) -> dict[str, np.ndarray]:
    """stress_qp.csv as columns, by their names without the unit (``y`` for ``y_m``, ``syy`` for
    ``syy_Pa``, ``weight`` for ``weight_m2``)."""
    data = np.genfromtxt(Path(workdir) / "stress_qp.csv", delimiter=",", names=True)
    assert data.dtype.names[:4] == ("x_m", "y_m", "weight_m2", "sxx_Pa"), data.dtype.names
    return {bare_name(name): np.asarray(data[name]) for name in data.dtype.names}


# ---------------------------------------------------------------------------------------------
# closed-form references (/work/shared/reference/README.md, "Slope plasticity")
# ---------------------------------------------------------------------------------------------
def infinite_slope_fs(c, phi_deg, gamma, z, beta_deg, m, gamma_w=9.81e3):
    """Limit-equilibrium factor of safety of an infinite slope with parallel seepage."""
    b = math.radians(beta_deg)
    return (c / (gamma * z * math.sin(b) * math.cos(b))
            + (1.0 - m * gamma_w / gamma) * math.tan(math.radians(phi_deg)) / math.tan(b))


def infinite_slope_critical_m(c, phi_deg, gamma, z, beta_deg, gamma_w=9.81e3):
    """Water table height ratio m at which the infinite-slope factor of safety is 1."""
    b = math.radians(beta_deg)
    fc = c / (gamma * z * math.sin(b) * math.cos(b))
    ff = math.tan(math.radians(phi_deg)) / math.tan(b)
    return (1.0 - (1.0 - fc) / ff) * gamma / gamma_w
