"""Pictures of stage results (PNG, matplotlib), from the files in a run folder only."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.tri as mtri  # noqa: E402
import meshio  # noqa: E402
import numpy as np  # noqa: E402

from .case import Case  # noqa: E402
from .stages.base import StageResult  # noqa: E402


def _triangulation(vtu: Path) -> tuple[mtri.Triangulation, dict[str, np.ndarray]]:
    mesh = meshio.read(vtu)
    tris = np.vstack([c.data for c in mesh.cells if c.type == "triangle"])
    data = {k: np.asarray(v).reshape(len(mesh.points), -1).squeeze(-1) if np.asarray(v).ndim > 1
            and np.asarray(v).shape[-1] == 1 else np.asarray(v) for k, v in mesh.point_data.items()}
    return mtri.Triangulation(mesh.points[:, 0], mesh.points[:, 1], tris), data


def _layer_outlines(ax, case: Case) -> None:
    for layer in case.section("slope")["layers"]:
        pts = np.array(layer["polygon"] + [layer["polygon"][0]])
        ax.plot(pts[:, 0], pts[:, 1], color="k", lw=0.8)


def plot_seepage(case: Case, result: StageResult) -> Path:
    """Total head colour map, phreatic line and seepage face: ``seepage.png``."""
    tri, data = _triangulation(result.folder / "seepage.vtu")
    fig, ax = plt.subplots(figsize=(9, 4.5))
    shading = ax.tricontourf(tri, data["head"], levels=20, cmap="viridis")
    fig.colorbar(shading, ax=ax, label="total head [m]")
    ax.tricontour(tri, data["head"], levels=20, colors="w", linewidths=0.3)
    _layer_outlines(ax, case)
    fig_data = result.figures
    if fig_data.get("phreatic_x"):
        ax.plot(fig_data["phreatic_x"], fig_data["phreatic_y"], color="#1f77ff", lw=2,
                label="phreatic line (pore pressure 0)")
    face = data.get("seepage_face")
    if face is not None and np.any(face > 0.5):
        sel = face > 0.5
        ax.plot(tri.x[sel], tri.y[sel], "o", ms=3, color="orange", label="seepage face")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    q = max(fig_data.get("discharge_in") or 0.0, fig_data.get("discharge_out") or 0.0)
    ax.set_title(f"{case.name}: steady seepage, discharge {q:.3g} m$^2$/s per m")
    ax.legend(loc="lower left", fontsize=8)
    path = result.folder / "seepage.png"
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


PLOTTERS = {"seepage": {"head_map": plot_seepage}}


def stage_figures(case: Case, result: StageResult) -> dict[str, str]:
    """Draw every figure of a stage; returns role -> file name."""
    out = {}
    for role, plotter in PLOTTERS.get(result.stage, {}).items():
        out[role] = plotter(case, result).name
    return out
