"""Small seepage problems built directly from case data (no case file needed)."""
from __future__ import annotations

import copy
from pathlib import Path

from orchestrator.case import SCHEMA, Case, _check_sections
from orchestrator.stages import seepage


def make_case(tmp_path: Path, layers: list[dict], mesh_size: float, seepage_keys: dict,
              refine: list | None = None) -> Case:
    """A validated Case from Python dicts, as a case file would give them."""
    raw = {"case": {"stages": ["seepage"]},
           "slope": {"mesh_size": mesh_size, "layers": copy.deepcopy(layers), "refine": refine or []},
           "seepage": dict(seepage_keys)}
    problems = []
    data = _check_sections(raw, SCHEMA, "test", "", problems)
    assert not problems, [str(p) for p in problems]
    return Case(tmp_path / "case.toml", "test", data)


def rectangular_dam(tmp_path: Path, length: float, height: float, h1: float, h2: float,
                    conductivity: float, mesh_size: float, **keys):
    layer = {"polygon": [[0.0, 0.0], [length, 0.0], [length, height], [0.0, height]],
             "conductivity": conductivity}
    case = make_case(tmp_path, [layer], mesh_size,
                     {"table_left": h1, "table_right": h2, "kr_min": 1e-6, **keys})
    return seepage.run(case, tmp_path / f"dam_{mesh_size:g}")


#: A case file of the Dupuit dam above: 10 m x 6 m, heads 5 and 1 m, seepage stage only (the
#: cheapest real case, for command-line and study tests).
DAM_CASE = """
[case]
stages = ["seepage"]
[slope]
mesh_size = 1.0
[[slope.layers]]
polygon = [[0, 0], [10, 0], [10, 6], [0, 6]]
conductivity = 1e-5
[seepage]
table_left = 5.0
table_right = 1.0
kr_min = 1e-6
"""
