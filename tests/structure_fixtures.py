"""Meshes and parameter sets for the stage-3 structural solver tests (freefem_scripts/structure.edp).

Meshes are built with the gmsh Python API and written as MSH 2.2 with one Physical Surface per
region and Physical Curves for every labelled boundary (gmshload takes the first element tag, the
physical group number, as region/label). A later refactor moves the builders into
orchestrator/meshing.py.

Every builder returns a dict of facts about the geometry (labels, control point, sizes) that the
tests use to set parameters and closed-form references.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import gmsh

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from orchestrator.freefem import run_script, write_params  # noqa: E402

FREE = 99  # label of boundary curves that carry no condition


# ---------------------------------------------------------------------------------------------
# gmsh helpers
# ---------------------------------------------------------------------------------------------
class _Gmsh:
    def __enter__(self):
        gmsh.initialize(interruptible=False)
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add("m")
        return self

    def __exit__(self, *exc):
        gmsh.finalize()
        return False


def _curves_in_box(x0, y0, x1, y1, eps=1e-7):
    return [t for (_, t) in gmsh.model.getEntitiesInBoundingBox(
        x0 - eps, y0 - eps, -1, x1 + eps, y1 + eps, 1, dim=1)]


def _label_curves(groups: dict[int, list[int]]):
    """Physical Curves: label -> curve tags; every other boundary curve gets FREE."""
    used = set()
    for label, tags in groups.items():
        tags = sorted(set(tags))
        if tags:
            gmsh.model.addPhysicalGroup(1, tags, label)
            used.update(tags)
    boundary = set()
    for (_, s) in gmsh.model.getEntities(2):
        for (_, c) in gmsh.model.getBoundary([(2, s)], oriented=False):
            boundary.add(abs(c))
    rest = sorted(boundary - used)
    if rest:
        gmsh.model.addPhysicalGroup(1, rest, FREE)


def _write(path: Path, lc: float):
    gmsh.option.setNumber("Mesh.CharacteristicLengthMax", lc)
    gmsh.option.setNumber("Mesh.CharacteristicLengthMin", lc / 4)
    gmsh.option.setNumber("Mesh.MshFileVersion", 2.2)
    gmsh.model.mesh.generate(2)
    gmsh.write(str(path))


def _rect_regions(rects: list[tuple[float, float, float, float]]):
    """OCC rectangles (x0, y0, x1, y1) made conforming; returns the surface tag of each rectangle."""
    occ = gmsh.model.occ
    tags = [occ.addRectangle(x0, y0, 0, x1 - x0, y1 - y0) for (x0, y0, x1, y1) in rects]
    if len(tags) == 1:
        occ.synchronize()
        return [[tags[0]]]
    _, mapping = occ.fragment([(2, t) for t in tags], [])
    occ.synchronize()
    return [[t for (_, t) in m] for m in mapping]


# ---------------------------------------------------------------------------------------------
# geometries
# ---------------------------------------------------------------------------------------------
def cantilever_wall(path: Path, height=3.0, t=0.3, lc=0.075):
    """Wall x in [0, t], y in [0, H]; base y=0 label 1, loaded face x=0 label 2; region 1."""
    with _Gmsh():
        (s,) = _rect_regions([(0, 0, t, height)])
        gmsh.model.addPhysicalGroup(2, s, 1)
        _label_curves({1: _curves_in_box(0, 0, t, 0), 2: _curves_in_box(0, 0, 0, height)})
        _write(path, lc)
    return {"regions": [1], "base": 1, "face": 2, "H": height, "t": t,
            "ctrl": (t / 2, height)}


def supported_wall(path: Path, height=3.0, t=0.25, lc=0.03):
    """Wall x in [0, t], y in [0, H]; base y=0 label 1, loaded face x=0 label 2, top y=H
    label 3; region 1. For walls held at both ends (propped, fixed-fixed)."""
    with _Gmsh():
        (s,) = _rect_regions([(0, 0, t, height)])
        gmsh.model.addPhysicalGroup(2, s, 1)
        _label_curves({1: _curves_in_box(0, 0, t, 0), 2: _curves_in_box(0, 0, 0, height),
                       3: _curves_in_box(0, height, t, height)})
        _write(path, lc)
    return {"regions": [1], "base": 1, "face": 2, "top": 3, "H": height, "t": t}


def bending_beam(path: Path, length=1.2, h=0.2, block=0.2, lc=0.025):
    """Beam x in [0, L] (region 1) + elastic loading block x in [L, L+block] (region 2),
    y in [-h/2, h/2]; symmetry face x=0 label 1; loaded end face x=L+block label 2."""
    with _Gmsh():
        s1, s2 = _rect_regions([(0, -h / 2, length, h / 2), (length, -h / 2, length + block, h / 2)])
        gmsh.model.addPhysicalGroup(2, s1, 1)
        gmsh.model.addPhysicalGroup(2, s2, 2)
        _label_curves({1: _curves_in_box(0, -h / 2, 0, h / 2),
                       2: _curves_in_box(length + block, -h / 2, length + block, h / 2)})
        _write(path, lc)
    return {"regions": [1, 2], "sym": 1, "end": 2, "L": length, "h": h, "ctrl": (length, h / 2)}


def quarter_cylinder(path: Path, a=0.1, b=0.2, lc=0.0125):
    """Quarter ring a <= r <= b in the first quadrant, region 1; inner arc label 1, outer arc 2,
    x = 0 edge label 3 (ux = 0), y = 0 edge label 4 (uy = 0)."""
    with _Gmsh():
        geo = gmsh.model.geo
        o = geo.addPoint(0, 0, 0)
        pa, pb = geo.addPoint(a, 0, 0), geo.addPoint(b, 0, 0)
        qa, qb = geo.addPoint(0, a, 0), geo.addPoint(0, b, 0)
        bottom = geo.addLine(pa, pb)
        outer = geo.addCircleArc(pb, o, qb)
        left = geo.addLine(qb, qa)
        inner = geo.addCircleArc(qa, o, pa)
        loop = geo.addCurveLoop([bottom, outer, left, inner])
        s = geo.addPlaneSurface([loop])
        geo.synchronize()
        gmsh.model.addPhysicalGroup(2, [s], 1)
        _label_curves({1: [inner], 2: [outer], 3: [left], 4: [bottom]})
        _write(path, lc)
    return {"regions": [1], "inner": 1, "outer": 2, "xsym": 3, "ysym": 4, "a": a, "b": b,
            "ctrl": (a, 0.0)}


def block(path: Path, w=1.0, h=1.0, lc=0.5):
    """Square block [0, w] x [0, h], region 1; bottom label 1, left 2, top 3, right 4."""
    with _Gmsh():
        (s,) = _rect_regions([(0, 0, w, h)])
        gmsh.model.addPhysicalGroup(2, s, 1)
        _label_curves({1: _curves_in_box(0, 0, w, 0), 2: _curves_in_box(0, 0, 0, h),
                       3: _curves_in_box(0, h, w, h), 4: _curves_in_box(w, 0, w, h)})
        _write(path, lc)
    return {"regions": [1], "bottom": 1, "left": 2, "top": 3, "right": 4, "w": w, "h": h,
            "ctrl": (w, h)}


def portal_frame(path: Path, span=3.0, hc=2.5, wc=0.3, db=0.5, lc=0.1):
    """Portal frame: left column (region 1) x in [0, wc], right column (region 2)
    x in [span-wc, span], both y in [0, hc]; beam (region 3) x in [0, span], y in [hc, hc+db].
    Labels: column bases (y = 0) 1; beam left end face (x = 0, y in [hc, hc+db]) 2 = impact;
    beam top face 3 = slab load."""
    with _Gmsh():
        s1, s2, s3 = _rect_regions([(0, 0, wc, hc), (span - wc, 0, span, hc), (0, hc, span, hc + db)])
        gmsh.model.addPhysicalGroup(2, s1, 1)
        gmsh.model.addPhysicalGroup(2, s2, 2)
        gmsh.model.addPhysicalGroup(2, s3, 3)
        _label_curves({1: _curves_in_box(0, 0, span, 0),
                       2: _curves_in_box(0, hc, 0, hc + db),
                       3: _curves_in_box(0, hc + db, span, hc + db)})
        _write(path, lc)
    return {"regions": [1, 2, 3], "base": 1, "impact": 2, "slab": 3, "span": span, "hc": hc,
            "wc": wc, "db": db, "ctrl": (0.0, hc + db)}


# ---------------------------------------------------------------------------------------------
# parameters and running
# ---------------------------------------------------------------------------------------------
def material(model=0, E=30e9, nu=0.2, rho=0.0, sy=0.0, c=0.0, phi=0.0, psi=None, thickness=1.0):
    return {"structMatModel": model, "structMatE": E, "structMatNu": nu, "structMatRho": rho, "structMatYield": sy,
            "structMatCohesion": c, "structMatFriction": phi, "structMatDilatancy": phi if psi is None else psi,
            "structMatThickness": thickness}


def params(regions: list[int], materials: list[dict], **over) -> dict:
    """A complete params.idp dict: defaults for everything, materials per region, overrides."""
    p = {
        "structPlaneMode": 0, "structDpMatch": 0, "structGravity": 0.0,
        "structFixedLabels": [], "structRollerXLabels": [], "structRollerYLabels": [],
        "structSectionLabels": [],
        "structSpringLabels": [], "structSpringKn": [], "structSpringKs": [],
        "structSlabLabels": [], "structSlabLoads": [], "structNDeadSteps": 1,
        "structImpactLabel": 2, "structImpactY": [0.0, 1.0], "structImpactP": [1.0, 1.0],
        "structCtrlX": 0.0, "structCtrlY": 0.0, "structCtrlDirX": 1.0, "structCtrlDirY": 0.0,
        "structPeakForce": 0.0, "structDispMax": -10.0, "structNSteps": 20, "structMaxCutbacks": 6,
        "structNewtonTol": 1e-9, "structNewtonMaxIt": 25, "structCapTol": 0.02, "structStopAtCapacity": False,
        "structYieldSecantDrop": 0.05,
        "structCutX0": [], "structCutY0": [], "structCutX1": [], "structCutY1": [], "structCutPoints": 100,
    }
    p["structRegionIds"] = [int(r) for r in regions]
    for key in materials[0]:
        values = [m[key] for m in materials]
        p[key] = [int(v) for v in values] if key == "structMatModel" else [float(v) for v in values]
    for key, value in over.items():
        if key not in p:
            raise KeyError(f"unknown structure parameter {key}")
        p[key] = value
    # lists of floats for real arrays, ints for label arrays
    for key in ("structImpactY", "structImpactP", "structSpringKn", "structSpringKs", "structSlabLoads",
                "structCutX0", "structCutY0", "structCutX1", "structCutY1"):
        p[key] = [float(v) for v in p[key]]
    for key in ("structFixedLabels", "structRollerXLabels", "structRollerYLabels", "structSectionLabels",
                "structSpringLabels", "structSlabLabels"):
        p[key] = [int(v) for v in p[key]]
    for key in ("structGravity", "structCtrlX", "structCtrlY", "structCtrlDirX", "structCtrlDirY", "structPeakForce", "structDispMax",
                "structNewtonTol", "structCapTol", "structYieldSecantDrop"):
        p[key] = float(p[key])
    return p


def run_structure(workdir: Path, p: dict, timeout: float = 240.0) -> dict:
    """Write params.idp next to mesh.msh, run structure.edp, return result.json (+ wall time)."""
    workdir = Path(workdir)
    write_params(workdir / "params.idp", p, header="structure solver test")
    t0 = time.monotonic()
    run_script("structure.edp", workdir, timeout=timeout)
    result = json.loads((workdir / "result.json").read_text())
    result["wall_time"] = time.monotonic() - t0
    return result


def section_My(sy, b, h):
    return sy * b * h * h / 6.0


def section_Mp(sy, b, h):
    return sy * b * h * h / 4.0


def timoshenko_cantilever_tip(q, H, t, b, E, nu, kappa=5.0 / 6.0):
    """Tip deflection of a cantilever of depth t, width b, under a line load q*b (q in Pa)."""
    inertia = b * t ** 3 / 12.0
    G = E / (2.0 * (1.0 + nu))
    w = q * b
    return w * H ** 4 / (8.0 * E * inertia) + w * H ** 2 / (2.0 * kappa * G * b * t)


def thick_cylinder_limit(sy, a, b):
    return 2.0 / math.sqrt(3.0) * sy * math.log(b / a)


def thick_cylinder_first_yield(sy, a, b, nu=0.5):
    """Internal pressure at first yield (von Mises, plane strain, sigma_z = nu(sigma_r+sigma_theta)).
    nu = 0.5 gives the textbook (sy/sqrt 3)(1 - a^2/b^2)."""
    k = a * a / (b * b)
    # at r = a: sqrt(J2) = p/(1-k) * sqrt(1 + k^2 (1-2nu)^2 / 3)
    return sy / math.sqrt(3.0) * (1.0 - k) / math.sqrt(1.0 + k * k * (1.0 - 2.0 * nu) ** 2 / 3.0)
