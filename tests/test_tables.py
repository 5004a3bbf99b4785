"""The propagation stage's CSV tables (orchestrator/tables.py): every column's name carries its
unit, the scripts write the names the reader knows, and a run folder written before the units
were added to the names still reads, by the new names."""
from __future__ import annotations

import re

import numpy as np
import pytest

from orchestrator import tables

from conftest import ROOT

#: The headers as the stage wrote them before the columns carried their units.
OLD_HEADERS = {
    "force.csv": "t,force,viscous,contact_length,area,front,dt,dt_limit,max_speed",
    "wall_pressure.csv": "step,t,dt,height,pressure",
    "pressure_at_peak.csv": "height,pressure",
    "pressure_at_windowed_peak.csv": "height,pressure",
    "energy.csv": "step,t,kinetic,potential_released,viscous_dissipation,drag_dissipation,"
                  "boundary_work,correction_work,numerical_dissipation,"
                  "time_stepping_dissipation,residual",
    "remesh.csv": "step,t,kind,area_before,area_after,quality_before,quality_after,nodes_before,"
                  "nodes_after,edge_cuts,inner_corners",
    "area_log.csv": "step,t,dt,area_start,after_move,after_project,after_snap,after_remesh,"
                    "remesh_kind,after_correction",
    "nodes_final.csv": "x,y,vx,vy,p,line",
}

#: Columns without a unit: counts, indices, flags and dimensionless ratios.
BARE = {"step", "kind", "quality_before", "quality_after", "nodes_before", "nodes_after",
        "edge_cuts", "inner_corners", "remesh_kind", "line"}


def test_every_column_but_the_counts_and_ratios_ends_in_its_unit():
    assert set(tables.COLUMNS) == set(OLD_HEADERS)
    for table, columns in tables.COLUMNS.items():
        for name in columns:
            assert re.fullmatch(r"[A-Za-z0-9_]+", name), name
            assert (name in BARE) != name.endswith(tables.UNIT_SUFFIXES), (table, name)


def test_the_scripts_write_the_headers_the_reader_knows():
    """Each table's header in propagation.edp and lib/propagation_*.idp is tables.header()
    (pressure_at_windowed_peak.csv is the orchestrator's, written with tables.header())."""
    scripts = ROOT / "freefem_scripts"
    text = "".join(p.read_text() for p in [scripts / "propagation.edp",
                                           *sorted((scripts / "lib").glob("propagation_*.idp"))])
    written = re.findall(r'<< "([A-Za-z0-9_,]+)\\n";', text)
    for table in tables.COLUMNS:
        if table == "pressure_at_windowed_peak.csv":
            continue
        assert tables.header(table) in written, table
    assert not set(OLD_HEADERS.values()) & set(written)


@pytest.mark.parametrize("table", sorted(OLD_HEADERS))
def test_an_old_table_reads_by_the_new_names(tmp_path, table):
    """A tiny table with the bare names of an older run folder reads by the names with units,
    the same values as the table written now."""
    n = len(tables.COLUMNS[table])
    row = ",".join(f"{k + 0.5:g}" for k in range(n))
    old, new = tmp_path / "old.csv", tmp_path / "new.csv"
    old.write_text(f"{OLD_HEADERS[table]}\n{row}\n{row}\n")
    new.write_text(f"{tables.header(table)}\n{row}\n{row}\n")
    a, b = tables.read_table(old), tables.read_table(new)
    assert list(a) == list(b) == list(tables.COLUMNS[table])
    for name in a:
        assert a[name].tolist() == b[name].tolist() == [a[name][0]] * 2
    assert a[tables.COLUMNS[table][-1]][0] == n - 0.5


def test_names_survive_genfromtxt_and_an_empty_table_has_empty_columns(tmp_path):
    path = tmp_path / "force.csv"
    path.write_text(tables.header("force.csv") + "\n")
    assert all(c.size == 0 for c in tables.read_table(path).values())
    path.write_text(tables.header("force.csv") + "\n" + ",".join(["1.25"] * 9) + "\n")
    data = np.genfromtxt(path, delimiter=",", names=True, ndmin=1)
    assert data.dtype.names == tables.COLUMNS["force.csv"]
    assert tables.read_table(path)["max_speed_m_per_s"].tolist() == [1.25]
    path.write_text(tables.header("force.csv") + "\n1,2\n")
    with pytest.raises(ValueError, match="columns"):
        tables.read_table(path)
