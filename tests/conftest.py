"""Shared test helpers."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CASES = ROOT / "cases"
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture
def demo_case_dir(tmp_path: Path) -> Path:
    """A private copy of the demo case folder."""
    target = tmp_path / "demo"
    shutil.copytree(CASES / "demo", target)
    return target


def triangle_sizes(msh_path: Path):
    """Centroids (n x 2, m) and longest edges (n, m) of the triangles of a gmsh mesh file."""
    import meshio
    import numpy as np

    msh = meshio.read(msh_path)
    tris = np.vstack([c.data for c in msh.cells if c.type == "triangle"])
    pts = msh.points[:, :2]
    longest = np.max([np.linalg.norm(pts[tris[:, i]] - pts[tris[:, (i + 1) % 3]], axis=1)
                      for i in range(3)], axis=0)
    return pts[tris].mean(axis=1), longest
