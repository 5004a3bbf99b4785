"""gmsh meshing: conforming regions, labelled boundaries, local refinement, MSH 2.2 for FreeFEM."""
from __future__ import annotations

import meshio
import numpy as np
import pytest
from shapely.geometry import Polygon

from orchestrator import meshing

from conftest import triangle_sizes

LAYERS = [[(0, 0), (60, 0), (60, 10), (0, 10)],
          [(0, 10), (60, 10), (60, 14), (40, 14), (20, 24), (0, 24)]]


def build(tmp_path, refinements=()):
    bounds = (0.0, 0.0, 60.0, 24.0)
    return meshing.mesh_regions(LAYERS, tmp_path / "mesh.msh", 2.0,
                                meshing.slope_classifier(bounds, 1e-6), refinements,
                                meshing.SLOPE_LABEL_NAMES)


def test_regions_are_conforming_and_keep_their_areas(tmp_path):
    info = build(tmp_path)
    assert (tmp_path / "mesh.msh").read_text().startswith("$MeshFormat\n2.2")
    for index, layer in enumerate(LAYERS):
        assert info.region_areas[index + 1] == pytest.approx(Polygon(layer).area, rel=1e-9)
    msh = meshio.read(tmp_path / "mesh.msh")
    tris = np.vstack([c.data for c in msh.cells if c.type == "triangle"])
    # Conforming: every interior edge is shared by exactly two triangles, so the boundary edges
    # (used once) are exactly the outer boundary: no hanging nodes along the layer interface.
    edges = np.sort(np.vstack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    outer_length = sum(np.linalg.norm(msh.points[a, :2] - msh.points[b, :2])
                       for (a, b) in np.unique(edges, axis=0)[counts == 1])
    union = Polygon([(0, 0), (60, 0), (60, 14), (40, 14), (20, 24), (0, 24)])
    assert outer_length == pytest.approx(union.length, rel=1e-9)


def test_boundaries_are_labelled(tmp_path):
    build(tmp_path)
    msh = meshio.read(tmp_path / "mesh.msh")
    lines = [(c.data, msh.cell_data["gmsh:physical"][i]) for i, c in enumerate(msh.cells)
             if c.type == "line"]
    length = {label: 0.0 for label in (1, 2, 3, 4)}
    for data, labels in lines:
        for (a, b), label in zip(data, labels):
            length[int(label)] += np.linalg.norm(msh.points[a, :2] - msh.points[b, :2])
    assert length[meshing.LABEL_LEFT] == pytest.approx(24.0)
    assert length[meshing.LABEL_RIGHT] == pytest.approx(14.0)
    assert length[meshing.LABEL_BASE] == pytest.approx(60.0)
    assert length[meshing.LABEL_GROUND] == pytest.approx(20 + np.hypot(20, 10) + 20)


def test_box_refinement_makes_smaller_elements_only_there(tmp_path):
    coarse = build(tmp_path / "a")
    fine = build(tmp_path / "b", [meshing.Refinement((15, 8, 45, 26), 0.5)])
    assert fine.n_triangles > 3 * coarse.n_triangles
    centroids, longest = triangle_sizes(fine.path)
    inside = ((centroids[:, 0] > 17) & (centroids[:, 0] < 43) & (centroids[:, 1] > 10)
              & (centroids[:, 1] < 24))
    far = centroids[:, 0] < 5
    assert np.median(longest[inside]) < 0.8
    assert np.median(longest[far]) > 1.5


def test_band_refinement_follows_the_polyline(tmp_path):
    """A refined band along a polyline (the slope stage's adaptive passes): small elements within
    its width, the global size far from it, a graded transition, regions and labels unchanged."""
    line = ((10.0, 12.0), (30.0, 6.0), (50.0, 12.0))
    band = meshing.RefineBand(line, size=0.4, width=1.5)
    bounds = (0.0, 0.0, 60.0, 24.0)
    info = meshing.mesh_regions(LAYERS, tmp_path / "mesh.msh", 2.0,
                                meshing.slope_classifier(bounds, 1e-6), (),
                                meshing.SLOPE_LABEL_NAMES, [band])
    assert info.region_areas[1] == pytest.approx(Polygon(LAYERS[0]).area, rel=1e-9)
    centroids, longest = triangle_sizes(info.path)
    from shapely.geometry import LineString, Point
    distance = np.array([LineString(line).distance(Point(c)) for c in centroids])
    assert np.median(longest[distance < 1.0]) < 1.3 * 0.4
    assert np.median(longest[distance > 6.0]) > 1.5
    graded = (distance > 2.5) & (distance < 3.5)   # 0.4 + 0.5 * (3 - 1.5) = 1.15 m
    assert 0.7 < np.median(longest[graded]) < 1.6
