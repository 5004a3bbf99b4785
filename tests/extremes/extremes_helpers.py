"""Helpers of the propagation and structure extremes (tests/extremes/test_*_extremes.py).

- ``toml_text``: a case dict back to TOML (the variants are written as case files and go through
  ``load_case``, so the schema checks them like a user's case);
- ``flume``: the propagation section's mass and boundary lines of the paper's flume
  (``cases/flume-45`` ... ``flume-65``) for any inclination, travel, runout and block size, with
  the per-angle Bingham mean pressure and bed slip of those cases;
- ``non_finite``: every number in a result that is NaN, infinite or null;
- ``names_a_setting``: whether a message tells the user which setting to change;
- ``record``: one JSON line per run (variant, outcome, time) in the file named by
  ``SLIDEPM_EXTREMES_LOG`` (not written otherwise): the source of the table in
  docs/performance.md.
"""
from __future__ import annotations

import json
import math
import os
import re
import time
from pathlib import Path

import numpy as np
from shapely.geometry import Point, Polygon

from orchestrator.case import toml_value
from orchestrator.tables import read_table

#: set SLIDEPM_EXTREMES_LOG=FILE to log every run's outcome (variant, outcome, time) as JSON lines
OUTCOMES = os.environ.get("SLIDEPM_EXTREMES_LOG")

G = 9.81
SAND_RHO, SAND_PHI = 1379.0, 41.0       # Table 1 (cases/flume-*)
BLOCK_H, DESIGN_PATH, T_ARRIVAL = 0.1, 1.8, 1.0


# ---------------------------------------------------------------------------------------------
# TOML
# ---------------------------------------------------------------------------------------------
def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _table(data: dict, name: str, header: str, out: list[str]) -> None:
    out.append(f"{header}{name}{header.replace('[', ']')}" if name else "")
    for k, v in data.items():
        if not isinstance(v, dict) and not _is_table_array(v):
            out.append(f"{k} = {toml_value(v)}")
    for k, v in data.items():
        if isinstance(v, dict):
            _table(v, f"{name}.{k}" if name else k, "[", out)
    for k, v in data.items():
        if _is_table_array(v):
            for item in v:
                _table(item, f"{name}.{k}" if name else k, "[[", out)


def toml_text(data: dict) -> str:
    """TOML for a case dict (sections, sub-tables, arrays of tables, numbers, text, lists)."""
    out: list[str] = []
    for name, section in data.items():
        _table(section, name, "[", out)
    return "\n".join(out) + "\n"


def write_case(folder: Path, data: dict) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "case.toml"
    path.write_text(toml_text(data))
    return path


# ---------------------------------------------------------------------------------------------
# the flume for any angle
# ---------------------------------------------------------------------------------------------
def flume(angle: float = 45.0, *, front: float | None = None, length: float = 0.3,
          thickness: float = BLOCK_H, runout: float = 0.3, incline: float | None = None,
          wall_height: float = 0.3, obstacle: float = 0.1, floor: float = 1.0) -> dict:
    """The keys of [propagation] that depend on the flume's geometry: the released block
    (``length`` x ``thickness`` on the incline, its front ``front`` m up the incline from its
    foot; by default 1.80 m - runout, so that the front travels Eq. 10's 1.80 m to the wall),
    the lines (back of the box, incline, runout of ``runout`` m, the obstacle's face
    (the wall), top and back, the floor behind it) and the per-angle calibration of
    cases/flume-*: Bingham mean pressure rho g cos(a) H / 2 and Navier bed slip
    rho g cos(a) H tan(41 deg) / (1.8 m / 1 s), with H = 0.1 m (the cases' block). With the
    defaults, angle 45 and 65 give cases/flume-45 and flume-65.

    runout = 0 puts the wall at the foot of the incline: the fluid's corner between incline and
    wall is then 90 - angle degrees."""
    front = DESIGN_PATH - runout if front is None else front
    a = math.radians(angle)
    up = np.array([-math.cos(a), math.sin(a)])      # along the incline, uphill
    nrm = np.array([math.sin(a), math.cos(a)])      # the incline's normal, into the fluid
    back = front + length
    incline = incline if incline is not None else max(2.15, back + 0.05)
    top = incline * up
    box_height = max(0.5, 2 * thickness)
    mass = [back * up, front * up, front * up + thickness * nrm, back * up + thickness * nrm]
    cos_h = SAND_RHO * G * math.cos(a) * BLOCK_H
    slip = cos_h * math.tan(math.radians(SAND_PHI)) / (DESIGN_PATH / T_ARRIVAL)
    x0, x1 = runout, runout + obstacle

    def line(p, q, condition, **extra):
        return {"start": [round(float(p[0]), 6), round(float(p[1]), 6)],
                "end": [round(float(q[0]), 6), round(float(q[1]), 6)],
                "condition": condition, **extra}

    lines = [line(top + box_height * nrm, top, "frictionless"),
             line(top, (0.0, 0.0), "slip", slip=round(slip, 3))]
    if runout > 0:
        lines.append(line((0.0, 0.0), (x0, 0.0), "slip", slip=round(slip, 3)))
    lines += [line((x0, 0.0), (x0, wall_height), "frictional", wall=True),
              line((x0, wall_height), (x1, wall_height), "frictional"),
              line((x1, wall_height), (x1, 0.0), "frictionless"),
              line((x1, 0.0), (x1 + floor, 0.0), "frictional")]
    return {"mass": [[round(float(p[0]), 6), round(float(p[1]), 6)] for p in mass],
            "lines": lines, "mean_pressure": round(0.5 * cos_h, 4)}


def flume_solid(lines: list[dict], depth: float = 3.0) -> Polygon:
    """The solid of a flume built by :func:`flume`: behind the chain of lines (fluid on their
    left), closed far below and uphill. A fluid node strictly inside it is inside an obstacle,
    however deep (the solver counts only nodes within propagation.solid_depth of a line)."""
    pts = [tuple(lines[0]["start"])] + [tuple(l["end"]) for l in lines]
    xs = [p[0] for p in pts]
    low = min(p[1] for p in pts) - depth
    left = min(xs) - depth
    ring = pts + [(pts[-1][0], low), (left, low), (left, pts[0][1])]
    poly = Polygon(ring)
    assert poly.is_valid and poly.area > 0, "flume solid is not a simple polygon"
    return poly


def nodes_inside(solid: Polygon, nodes_csv: Path, tol: float) -> int:
    """Fluid nodes of ``nodes_final.csv`` more than ``tol`` inside the solid."""
    nodes = read_table(nodes_csv)
    boundary = solid.exterior
    return sum(1 for x, y in zip(nodes["x_m"], nodes["y_m"])
               if solid.contains(p := Point(float(x), float(y)))
               and boundary.distance(p) > tol)


def read_columns(path: Path) -> dict[str, np.ndarray]:
    """The columns of one of the propagation stage's CSV tables by their names with units
    (orchestrator/tables.py); {} when it has no row."""
    columns = read_table(path)
    return columns if any(len(c) for c in columns.values()) else {}


# ---------------------------------------------------------------------------------------------
# checks shared by both suites
# ---------------------------------------------------------------------------------------------
def non_finite(obj, path: str = "") -> list[str]:
    """Paths of every NaN, inf or null number in a result (json null stands for a non-finite
    number: the FreeFEM json writer writes NaN and |x| > 1e300 as null)."""
    bad: list[str] = []
    if obj is None:
        bad.append(path or "<value>")
    elif isinstance(obj, float):
        if not math.isfinite(obj):
            bad.append(path)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            bad += non_finite(v, f"{path}.{k}" if path else k)
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            bad += non_finite(v, f"{path}[{i}]")
    return bad


#: words that tell the user what to change: case keys, the solver's parameter names (they are
#: the case keys' counterparts: propDt = propagation.time_step, propMeshSize = mesh_size, ...)
SETTING_WORDS = ("time_step", "mesh_size", "move_fraction", "correction_limit", "time_limit",
                 "displacement_cap", "load_steps", "max_cutbacks", "newton_tolerance",
                 "yield_stress", "young_modulus", "thickness", "propDt", "propMeshSize",
                 "propMoveFraction", "propCorrMaxTotal", "propWallTimeLimit", "structDispMax",
                 "structNSteps", "structMaxCutbacks", "structNewtonTol", "structMatYield", "structMatE")


def names_a_setting(message: str) -> bool:
    """True when the message names a setting to change (a case key or its solver parameter)."""
    return any(re.search(rf"\b{re.escape(w)}\b", message) for w in SETTING_WORDS)


def record(suite: str, variant: str, outcome: str, seconds: float, **extra) -> None:
    """Append one run's outcome to $SLIDEPM_EXTREMES_LOG (for the docs table), if set."""
    if not OUTCOMES:
        return
    with open(OUTCOMES, "a") as f:
        f.write(json.dumps({"suite": suite, "variant": variant, "outcome": outcome,
                            "seconds": round(seconds, 1), "when": time.strftime("%Y-%m-%d %H:%M"),
                            **extra}) + "\n")
