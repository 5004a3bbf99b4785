"""The propagation stage's CSV tables, read by their column names.

Every column's name ends in its SI unit, as in the structure's curve.csv (``force_N``): the flow
is 2D, so forces are N per metre of width (``_N_per_m``), areas m2 per metre (``_m2``), energies
J per metre (``_J_per_m``); pressures ``_Pa``, speeds ``_m_per_s``, times ``_s``, lengths
``_m``. Counts, indices, flags and dimensionless ratios keep bare names (``step``, ``kind``,
``line``, ``quality_before``). The names hold only letters, digits and underscores, so that
``numpy.genfromtxt(names=True)`` keeps them as written.

:func:`read_table` reads a table by these names, also from a run folder written before the
units were added to the names (``t``, ``force``, ``height``, ...), so that an older run folder
still reports.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

#: The columns of each table the propagation stage writes (propagation.edp and its
#: lib/propagation_*.idp; pressure_at_windowed_peak.csv by orchestrator/stages/propagation.py).
COLUMNS: dict[str, tuple[str, ...]] = {
    "force.csv": ("t_s", "force_N_per_m", "viscous_N_per_m", "contact_length_m", "area_m2",
                  "front_m", "dt_s", "dt_limit_s", "max_speed_m_per_s"),
    "wall_pressure.csv": ("step", "t_s", "dt_s", "height_m", "pressure_Pa"),
    "pressure_at_peak.csv": ("height_m", "pressure_Pa"),
    "pressure_at_windowed_peak.csv": ("height_m", "pressure_Pa"),
    "energy.csv": ("step", "t_s", "kinetic_J_per_m", "potential_released_J_per_m",
                   "viscous_dissipation_J_per_m", "drag_dissipation_J_per_m",
                   "boundary_work_J_per_m", "correction_work_J_per_m",
                   "numerical_dissipation_J_per_m", "time_stepping_dissipation_J_per_m",
                   "residual_J_per_m"),
    "remesh.csv": ("step", "t_s", "kind", "area_before_m2", "area_after_m2", "quality_before",
                   "quality_after", "nodes_before", "nodes_after", "edge_cuts", "inner_corners"),
    "area_log.csv": ("step", "t_s", "dt_s", "area_start_m2", "after_move_m2", "after_project_m2",
                     "after_snap_m2", "after_remesh_m2", "remesh_kind", "after_correction_m2"),
    "nodes_final.csv": ("x_m", "y_m", "vx_m_per_s", "vy_m_per_s", "p_Pa", "line"),
}

#: Unit suffixes of the column names, the longer first (``_m_per_s`` before ``_s``).
UNIT_SUFFIXES = ("_m_per_s", "_N_per_m", "_J_per_m", "_m2", "_Pa", "_s", "_m")


def bare_name(name: str) -> str:
    """A column's name without its unit: its name in a run folder written before the units."""
    for suffix in UNIT_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


#: Old (bare) column name -> its name with the unit; the same in every table.
OLD_NAMES: dict[str, str] = {bare_name(n): n for cols in COLUMNS.values() for n in cols}
assert all(OLD_NAMES[bare_name(n)] == n for cols in COLUMNS.values() for n in cols), \
    "a bare column name stands for two named ones"


def column_name(name: str) -> str:
    """The current name of a column read from a table's header (an old bare name renamed)."""
    name = name.strip()
    return OLD_NAMES.get(name, name)


def header(table: str) -> str:
    """The header line (no newline) of one of the stage's tables: ``"height_m,pressure_Pa"``."""
    return ",".join(COLUMNS[table])


def read_table(path) -> dict[str, np.ndarray]:
    """The columns of one of the propagation stage's CSV tables by their names with units (the
    bare names of a run folder written before them renamed), each a float array, one value per
    row (empty when the table has its header only)."""
    path = Path(path)
    with open(path, newline="") as f:
        reader = csv.reader(f)
        names = [column_name(h) for h in next(reader, [])]
        if not names:
            raise ValueError(f"{path}: no header line")
        rows = [[float(c) for c in row] for row in reader if row]
    if any(len(row) != len(names) for row in rows):
        raise ValueError(f"{path}: a row does not have the {len(names)} columns of the header")
    values = np.array(rows, float).reshape(len(rows), len(names))
    return {name: values[:, k].copy() for k, name in enumerate(names)}
