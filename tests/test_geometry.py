"""Slope geometry and the triggered mass (convex hull of the displacement jump, clipped)."""
import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from orchestrator import geometry

LAYERS = [[(0, 0), (60, 0), (60, 10), (0, 10)],
          [(0, 10), (60, 10), (60, 14), (40, 14), (20, 24), (0, 24)]]


def test_ground_surface_runs_left_to_right_without_sides_or_base():
    outline = geometry.slope_outline(LAYERS)
    ground = geometry.ground_surface(outline)
    assert list(ground.coords) == [(0, 24), (20, 24), (40, 14), (60, 14)]
    assert geometry.surface_elevation_at(outline, 30) == pytest.approx(19.0)
    assert geometry.base_elevation_at(outline, 30) == pytest.approx(0.0)


def test_triggered_mass_is_the_clipped_hull_of_the_jumping_nodes():
    outline = geometry.slope_outline(LAYERS)
    ground = geometry.ground_surface(outline)
    xs, ys = np.meshgrid(np.linspace(0, 60, 241), np.linspace(0, 24, 97))
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    inside = np.array([outline.covers(Point(p)) for p in pts])
    pts = pts[inside]
    # A circular slip: nodes within 16 m of (34, 30) move by 1 m, the rest by 1 mm.
    jump = np.where(np.hypot(pts[:, 0] - 34, pts[:, 1] - 30) < 16, 1.0, 1e-3)
    mass = geometry.triggered_mass(pts, jump, 0.1, outline, ground)
    expected = Point(34, 30).buffer(16, 256).intersection(outline)
    # The hull of grid nodes inside the circle is inset by under a grid cell (0.25 m) along the arc.
    assert mass.area == pytest.approx(expected.area, rel=0.05)
    assert mass.polygon.within(outline.buffer(1e-9))
    assert mass.ground_part.length > 0 and mass.failure_surface.length > 0
    # The ground part lies on the ground surface, the failure surface below it.
    assert mass.ground_part.distance(ground) < 1e-6
    assert mass.ground_part.length + mass.failure_surface.length == pytest.approx(
        mass.polygon.exterior.length, rel=1e-6)
    assert geometry.triggered_mass(pts, jump, 2.0, outline, ground) is None


def test_polyline_coordinates_round_trip():
    outline = geometry.slope_outline(LAYERS)
    lines = geometry.polyline_coordinates(geometry.ground_surface(outline))
    assert lines == [[[0, 24], [20, 24], [40, 14], [60, 14]]]


def test_nodes_thrown_far_from_the_mechanism_do_not_stretch_its_hull():
    """Issue 20: in a diverged iterate two crest nodes jumped by 42 m; at the threshold they and
    the mechanism qualify, and the hull of all of them is not the sliding mass. With a link
    distance, the largest group of nodes within it of each other is the mass."""
    outline = geometry.slope_outline(LAYERS)
    ground = geometry.ground_surface(outline)
    xs, ys = np.meshgrid(np.linspace(0, 60, 241), np.linspace(0, 24, 97))
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    pts = pts[np.array([outline.covers(Point(p)) for p in pts])]
    jump = np.where(np.hypot(pts[:, 0] - 34, pts[:, 1] - 30) < 16, 1.0, 1e-3)
    thrown = np.argsort(np.hypot(pts[:, 0] - 2, pts[:, 1] - 24))[:2]   # two nodes at the far crest
    jump[thrown] = 42.0
    clean = geometry.triggered_mass(pts, np.where(jump > 40, 1e-3, jump), 0.1, outline, ground)
    stretched = geometry.triggered_mass(pts, jump, 0.1, outline, ground)
    linked = geometry.triggered_mass(pts, jump, 0.1, outline, ground, link=0.75)
    assert stretched.area > 1.3 * clean.area
    assert linked.area == pytest.approx(clean.area, rel=1e-9)
    assert linked.n_nodes == clean.n_nodes
