"""Polygons to conforming triangular meshes, through the gmsh Python API (nothing else imports gmsh).

Each region polygon becomes one physical surface (tag = region index + 1, which FreeFEM reads as
the triangle label), shared interfaces are made conforming by OCC fragmentation, and each curve
of the outer boundary gets a label from a classifier. The file is MSH 2.2, the newest version
FreeFEM's ``gmshload`` reads.
"""
from __future__ import annotations

import signal
import threading

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

Coordinates = Sequence[Sequence[float]]

#: Boundary labels of every slope mesh (FreeFEM scripts use the same numbers).
LABEL_GROUND, LABEL_BASE, LABEL_LEFT, LABEL_RIGHT = 1, 2, 3, 4
SLOPE_LABEL_NAMES = {LABEL_GROUND: "ground_surface", LABEL_BASE: "base",
                     LABEL_LEFT: "left", LABEL_RIGHT: "right"}


@dataclass(frozen=True)
class Refinement:
    """Element size ``size`` [m] inside the box ``(x0, y0, x1, y1)`` [m]."""

    box: tuple[float, float, float, float]
    size: float


@dataclass(frozen=True)
class RefineBand:
    """Element size ``size`` [m] within ``width`` [m] of the polyline ``line`` ([[x, y], ...],
    m), growing by ``growth`` m per m of distance beyond it (up to the global size)."""

    line: tuple[tuple[float, float], ...]
    size: float
    width: float
    growth: float = 0.5


@dataclass
class MeshInfo:
    path: Path
    n_nodes: int
    n_triangles: int
    min_size: float  # shortest triangle edge [m]
    max_size: float  # longest triangle edge [m]
    region_areas: dict[int, float] = field(default_factory=dict)  # m2 per region label


#: A classifier gets (midpoint, unit tangent, unit outward normal) of an outer boundary curve
#: and returns its label (a positive int).
Classifier = Callable[[np.ndarray, np.ndarray, np.ndarray], int]


def slope_classifier(bounds: tuple[float, float, float, float], tol: float) -> Classifier:
    """Left/right sides are the vertical edges at the extreme x; the rest is base or ground by
    the sign of the outward normal's vertical component."""
    xmin, _, xmax, _ = bounds

    def classify(mid: np.ndarray, tangent: np.ndarray, normal: np.ndarray) -> int:
        vertical = abs(tangent[0]) < 1e-6
        if vertical and abs(mid[0] - xmin) < tol:
            return LABEL_LEFT
        if vertical and abs(mid[0] - xmax) < tol:
            return LABEL_RIGHT
        return LABEL_BASE if normal[1] < 0 else LABEL_GROUND

    return classify


def mesh_regions(
    regions: Sequence[Coordinates],
    path: Path,
    size: float,
    classify: Classifier,
    refinements: Sequence[Refinement] = (),
    label_names: dict[int, str] | None = None,
    bands: Sequence[RefineBand] = (),
) -> MeshInfo:
    """Mesh the polygons ``regions`` (each a list of (x, y) in m, not repeated at the end) into
    one conforming triangular mesh with global element size ``size`` [m], local box
    ``refinements`` and refined ``bands`` along polylines; write MSH 2.2 to ``path``."""
    import gmsh  # imported here so that `slidepm validate` never needs it

    path = Path(path)
    polygons = [Polygon(r) for r in regions]
    union = shapely.union_all(polygons)
    minx, miny, maxx, maxy = union.bounds
    tol = 1e-6 * max(maxx - minx, maxy - miny)

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.Verbosity", 1)
        gmsh.model.add("slidepm")
        occ = gmsh.model.occ
        surfaces = []
        for coords in regions:
            points = [occ.addPoint(float(x), float(y), 0.0) for x, y in coords]
            lines = [occ.addLine(points[i], points[(i + 1) % len(points)]) for i in range(len(points))]
            loop = occ.addCurveLoop(lines)
            surfaces.append(occ.addPlaneSurface([loop]))
        if len(surfaces) > 1:
            occ.fragment([(2, s) for s in surfaces], [])
        occ.synchronize()

        # Assign each surface of the fragmented model to the region polygon containing it.
        all_surfaces = [tag for _, tag in gmsh.model.getEntities(2)]
        members: dict[int, list[int]] = {}
        for tag in all_surfaces:
            cx, cy, _ = occ.getCenterOfMass(2, tag)
            owner = min(range(len(polygons)), key=lambda i: polygons[i].distance(Point(cx, cy)))
            members.setdefault(owner, []).append(tag)
        for index in range(len(polygons)):
            group = gmsh.model.addPhysicalGroup(2, members.get(index, []), tag=index + 1)
            gmsh.model.setPhysicalName(2, group, f"region{index + 1}")

        outer = gmsh.model.getBoundary([(2, t) for t in all_surfaces], combined=True, oriented=False)
        by_label: dict[int, list[int]] = {}
        for _, curve in outer:
            curve = abs(curve)
            lo, hi = gmsh.model.getParametrizationBounds(1, curve)
            a = np.array(gmsh.model.getValue(1, curve, [lo[0]])[:2])
            b = np.array(gmsh.model.getValue(1, curve, [hi[0]])[:2])
            mid = 0.5 * (a + b)
            tangent = (b - a) / np.linalg.norm(b - a)
            normal = np.array([tangent[1], -tangent[0]])
            eps = 1e-4 * max(maxx - minx, maxy - miny)
            if union.contains(Point(*(mid + eps * normal))):
                normal = -normal
            by_label.setdefault(classify(mid, tangent, normal), []).append(curve)
        for label, curves in sorted(by_label.items()):
            group = gmsh.model.addPhysicalGroup(1, curves, tag=label)
            name = (label_names or {}).get(label, f"boundary{label}")
            gmsh.model.setPhysicalName(1, group, name)

        fields = []
        for ref in refinements:
            fid = gmsh.model.mesh.field.add("Box")
            x0, y0, x1, y1 = ref.box
            gmsh.model.mesh.field.setNumber(fid, "VIn", ref.size)
            gmsh.model.mesh.field.setNumber(fid, "VOut", size)
            gmsh.model.mesh.field.setNumber(fid, "XMin", min(x0, x1))
            gmsh.model.mesh.field.setNumber(fid, "XMax", max(x0, x1))
            gmsh.model.mesh.field.setNumber(fid, "YMin", min(y0, y1))
            gmsh.model.mesh.field.setNumber(fid, "YMax", max(y0, y1))
            gmsh.model.mesh.field.setNumber(fid, "Thickness", 2 * size)
            fields.append(fid)
        if fields:
            fmin = gmsh.model.mesh.field.add("Min")
            gmsh.model.mesh.field.setNumbers(fmin, "FieldsList", fields)
            gmsh.model.mesh.field.setAsBackgroundMesh(fmin)
            gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        if bands:
            lines = [(LineString(b.line), b) for b in bands]

            def band_size(dim, tag, x, y, z, lc):
                return min([lc] + [b.size + b.growth * max(0.0, line.distance(Point(x, y)) - b.width)
                                   for line, b in lines])

            gmsh.model.mesh.setSizeCallback(band_size)
        gmsh.option.setNumber("Mesh.MeshSizeMax", size)
        gmsh.option.setNumber("Mesh.MeshSizeMin",
                              min([size] + [r.size for r in refinements] + [b.size for b in bands]) / 4)
        gmsh.option.setNumber("Mesh.CharacteristicLengthFromPoints", 0 if fields else 1)
        for _, tag in gmsh.model.getEntities(0):
            gmsh.model.mesh.setSize([(0, tag)], size)
        gmsh.option.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay: well-shaped triangles
        gmsh.model.mesh.generate(2)
        gmsh.option.setNumber("Mesh.MshFileVersion", 2.2)
        gmsh.option.setNumber("Mesh.SaveAll", 0)
        path.parent.mkdir(parents=True, exist_ok=True)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
        _restore_signal_handlers()
    return read_mesh_info(path)


def _restore_signal_handlers() -> None:
    """gmsh installs its own C-level handlers of SIGINT, SIGTERM and friends, which end the
    process without Python knowing: register Python's own again, so that slidepm's (stop the
    FreeFEM child, record the stage as interrupted) keep working after a mesh was made."""
    if threading.current_thread() is not threading.main_thread():
        return  # a worker thread (a Dask worker) neither can nor needs to: its process handles them
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        handler = signal.getsignal(signum)
        if handler is not None:
            signal.signal(signum, handler)


def read_mesh_info(path: Path) -> MeshInfo:
    """Counts, edge lengths and region areas of a written mesh (read back with meshio)."""
    import meshio

    msh = meshio.read(path)
    pts = msh.points[:, :2]
    tri_blocks = [(i, c.data) for i, c in enumerate(msh.cells) if c.type == "triangle"]
    tris = np.vstack([d for _, d in tri_blocks])
    phys = np.concatenate([msh.cell_data["gmsh:physical"][i] for i, _ in tri_blocks])
    edges = np.concatenate([
        np.linalg.norm(pts[tris[:, a]] - pts[tris[:, b]], axis=1) for a, b in ((0, 1), (1, 2), (2, 0))
    ])
    p0, p1, p2 = pts[tris[:, 0]], pts[tris[:, 1]], pts[tris[:, 2]]
    areas = 0.5 * np.abs((p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1])
                         - (p2[:, 0] - p0[:, 0]) * (p1[:, 1] - p0[:, 1]))
    region_areas = {int(r): float(areas[phys == r].sum()) for r in np.unique(phys)}
    used = np.unique(tris)
    return MeshInfo(Path(path), int(used.size), int(len(tris)), float(edges.min()),
                    float(edges.max()), region_areas)
