"""Plane geometry shared by the stages: the slope outline, its ground surface, the triggered mass.

Polygons and clipping are shapely's, convex hulls scipy's; nothing here is hand-rolled.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError, cKDTree
from shapely.geometry import LineString, MultiLineString, Polygon
from shapely.ops import linemerge

Coordinates = Sequence[Sequence[float]]


def slope_outline(layers: Sequence[Coordinates]) -> Polygon:
    """Union of the layer polygons [m]."""
    return shapely.union_all([Polygon(p) for p in layers])


def _vertical_cut(outline: Polygon, x: float):
    _, miny, _, maxy = outline.bounds
    return outline.intersection(LineString([(x, miny - 1), (x, maxy + 1)]))


def surface_elevation_at(outline: Polygon, x: float) -> float:
    """Highest elevation [m] of the model at abscissa ``x`` [m]."""
    return float(_vertical_cut(outline, x).bounds[3])


def base_elevation_at(outline: Polygon, x: float) -> float:
    """Lowest elevation [m] of the model at abscissa ``x`` [m]."""
    return float(_vertical_cut(outline, x).bounds[1])


def ground_surface(outline: Polygon) -> LineString:
    """The ground surface of a slope model: its outer boundary without the vertical sides at the
    extreme x and without the base (edges whose outward normal points down), as one polyline from
    left to right. Same rule as the mesh labels (meshing.slope_classifier)."""
    ring = shapely.geometry.polygon.orient(outline, sign=1.0).exterior  # anticlockwise
    xmin, _, xmax, _ = outline.bounds
    tol = 1e-9 * max(xmax - xmin, 1.0)
    coords = np.asarray(ring.coords)
    pieces = []
    for a, b in zip(coords[:-1], coords[1:]):
        t = b - a
        vertical = abs(t[0]) < tol
        if vertical and (abs(a[0] - xmin) < tol or abs(a[0] - xmax) < tol):
            continue
        outward_y = -t[0]  # anticlockwise ring: outward normal = (t_y, -t_x)
        if outward_y < 0:
            continue
        pieces.append(LineString([a, b]))
    merged = linemerge(MultiLineString(pieces))
    if merged.geom_type == "MultiLineString":
        merged = max(merged.geoms, key=lambda g: g.length)
    if merged.coords[0][0] > merged.coords[-1][0]:
        merged = LineString(list(merged.coords)[::-1])
    return merged


@dataclass
class TriggeredMass:
    """The mass set in motion: nodes whose displacement jump exceeds ``threshold`` [m], their
    convex hull clipped to the soil."""

    polygon: Polygon  # m
    area: float  # m2 per m width
    threshold: float  # m, absolute jump threshold used
    n_nodes: int  # nodes above the threshold
    ground_part: LineString | MultiLineString  # part of the ground surface bounding the mass
    failure_surface: LineString | MultiLineString  # the rest of its boundary (inside the soil)


def connected_mechanism(points: np.ndarray, link: float) -> np.ndarray:
    """The largest group of ``points`` (n x 2, m) linked by distances of at most ``link`` (m):
    the sliding mass, without the few nodes a diverged iterate throws far from it."""
    if len(points) < 2 or link <= 0:
        return points
    pairs = cKDTree(points).query_pairs(link, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(points), len(points)))
    _, label = connected_components(graph, directed=False)
    return points[label == np.bincount(label).argmax()]


def triggered_mass(points: np.ndarray, jump: np.ndarray, threshold: float, outline: Polygon,
                   ground: LineString, link: float = 0.0) -> TriggeredMass | None:
    """Convex hull of the ``points`` (n x 2, m) whose ``jump`` (n, m) exceeds ``threshold`` (m),
    clipped to ``outline``; with ``link`` > 0 (m), of the largest group of them linked by at
    most that distance (:func:`connected_mechanism`). None when fewer than three non-collinear
    nodes qualify."""
    selected = np.asarray(points)[np.asarray(jump) > threshold]
    selected = connected_mechanism(selected, link)
    if len(selected) < 3:
        return None
    try:
        hull = ConvexHull(selected)
    except QhullError:
        return None
    polygon = Polygon(selected[hull.vertices]).intersection(outline)
    if polygon.geom_type != "Polygon":
        polygon = max(getattr(polygon, "geoms", [polygon]), key=lambda g: g.area)
    if polygon.is_empty or polygon.area <= 0:
        return None
    boundary = polygon.exterior
    tol = 1e-6 * max(outline.bounds[2] - outline.bounds[0], 1.0)
    ground_part = boundary.intersection(ground.buffer(tol))
    failure = boundary.difference(ground.buffer(tol))
    return TriggeredMass(polygon, float(polygon.area), float(threshold), int(len(selected)),
                         _as_lines(ground_part), _as_lines(failure))


def _as_lines(geom):
    if geom.geom_type in ("LineString", "MultiLineString"):
        merged = linemerge(geom) if geom.geom_type == "MultiLineString" else geom
        return merged
    lines = [g for g in getattr(geom, "geoms", []) if g.geom_type == "LineString"]
    return linemerge(MultiLineString(lines)) if lines else LineString()


def polyline_coordinates(geom) -> list[list[list[float]]]:
    """A line or lines as lists of [x, y] polylines (for result JSON)."""
    if geom.is_empty:
        return []
    parts = geom.geoms if geom.geom_type == "MultiLineString" else [geom]
    return [[[float(x), float(y)] for x, y in part.coords] for part in parts]


# ---------------------------------------------------------------------------------------------
# the building section
# ---------------------------------------------------------------------------------------------
#: Boundary labels of structure meshes (freefem_scripts/structure.edp reads them from params).
LABEL_FREE, LABEL_SUPPORT, LABEL_IMPACT, LABEL_SLAB0 = 1, 2, 3, 10


def building_body(members: Sequence[Coordinates]) -> Polygon | shapely.MultiPolygon:
    return shapely.union_all([Polygon(m) for m in members])


def boundary_pieces(members: Sequence[Coordinates]) -> list[LineString]:
    """The outer boundary of the building (exterior and room outlines) split at every member
    vertex: the straight pieces gmsh will make after fragmenting the members."""
    body = building_body(members)
    vertices = shapely.MultiPoint([pt for m in members for pt in m])
    rings = [body.exterior, *body.interiors] if body.geom_type == "Polygon" else \
        [r for g in body.geoms for r in (g.exterior, *g.interiors)]
    pieces = []
    for ring in rings:
        coords = list(ring.coords)
        for a, b in zip(coords[:-1], coords[1:]):
            seg = LineString([a, b])
            cuts = sorted({seg.project(shapely.Point(p)) for p in vertices.geoms
                           if seg.distance(shapely.Point(p)) < 1e-9 * max(seg.length, 1.0)}
                          | {0.0, seg.length})
            for s0, s1 in zip(cuts[:-1], cuts[1:]):
                if s1 - s0 > 1e-12:
                    pieces.append(LineString([seg.interpolate(s0), seg.interpolate(s1)]))
    return pieces


def structure_classifier(body, flow_sign: float, support_level: float,
                         slab_segments: Sequence[Coordinates]):
    """Label an outer boundary piece from its midpoint, unit tangent and outward normal:
    support (faces down at the support level), impacted wall (faces uphill, against the flow,
    and nothing of the building stands in front of it), slab load k (lies on slab segment k),
    free otherwise."""
    minx, miny, maxx, maxy = body.bounds
    size = max(maxx - minx, maxy - miny)
    tol = 1e-6 * size
    far = size + 10.0
    slabs = [LineString(s) for s in slab_segments]

    def classify(mid, tangent, normal) -> int:
        mid = np.asarray(mid, float)
        if normal[1] < -0.9 and abs(mid[1] - support_level) < tol:
            return LABEL_SUPPORT
        for k, slab in enumerate(slabs):
            (ax, ay), (bx, by) = slab.coords[0], slab.coords[-1]
            parallel = abs(tangent[0] * (by - ay) - tangent[1] * (bx - ax)) < 1e-6 * slab.length
            if parallel and slab.distance(shapely.Point(mid)) < tol:
                return LABEL_SLAB0 + k
        if normal[0] * flow_sign < -0.9:
            start = mid + 1e-6 * size * np.asarray(normal)
            ray = LineString([start, start - flow_sign * np.array([far, 0.0])])
            if not ray.intersects(body):
                return LABEL_IMPACT
        return LABEL_FREE

    return classify


def outward_normal(body, piece: LineString) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Midpoint, unit tangent and outward unit normal of a boundary piece of ``body``."""
    a, b = np.asarray(piece.coords[0]), np.asarray(piece.coords[-1])
    mid, tangent = 0.5 * (a + b), (b - a) / np.linalg.norm(b - a)
    normal = np.array([tangent[1], -tangent[0]])
    eps = 1e-5 * max(body.bounds[2] - body.bounds[0], body.bounds[3] - body.bounds[1])
    if body.contains(shapely.Point(*(mid + eps * normal))):
        normal = -normal
    return mid, tangent, normal


def member_cuts(polygon: Coordinates, n: int) -> tuple[list[LineString], list[float], np.ndarray]:
    """``n`` cuts across a member, perpendicular to the long axis of its minimum rotated
    rectangle, at equal spacing (half a spacing from each end), each shrunk by 0.1 % to stay
    inside and oriented so that its normal is the axis (N > 0 in tension along the member). Returns the cuts, their positions along the axis [m] from the axis start, and the
    axis's unit vector."""
    poly = Polygon(polygon)
    rect = np.asarray(poly.minimum_rotated_rectangle.exterior.coords)[:4]
    sides = [rect[1] - rect[0], rect[2] - rect[1]]
    axis = max(sides, key=np.linalg.norm)
    length = float(np.linalg.norm(axis))
    axis = axis / length
    if abs(axis[1]) > abs(axis[0]):
        axis = axis if axis[1] > 0 else -axis  # vertical members run upwards
    elif axis[0] < 0:
        axis = -axis  # horizontal members run to the right
    across = np.array([-axis[1], axis[0]])
    proj = rect @ axis
    origin = rect.mean(axis=0) - (rect.mean(axis=0) @ axis) * axis
    reach = 2 * max(np.linalg.norm(s) for s in sides)
    cuts, positions = [], []
    lo = proj.min()
    for i in range(n):
        s = lo + (i + 0.5) * length / n
        centre = origin + s * axis
        line = LineString([centre - reach * across, centre + reach * across]).intersection(poly)
        if line.is_empty:
            continue
        if line.geom_type != "LineString":
            line = max(line.geoms, key=lambda g: g.length)
        a, b = np.asarray(line.coords[0]), np.asarray(line.coords[-1])
        if (b - a) @ np.array([axis[1], -axis[0]]) < 0:
            a, b = b, a  # orient t so that the cut's normal (t turned +90 deg) is the axis
        mid, half = 0.5 * (a + b), 0.5 * (b - a) * 0.999
        cuts.append(LineString([mid - half, mid + half]))
        positions.append(float(s - lo))
    return cuts, positions, axis
