"""Whole fields against committed files, one small run per stage (tests/field_cases.py), as
OpenGeoSys compares its reference cases: every vertex and every value of the named fields
within |value - expected| <= absolute + relative x |expected|. An intended change is recorded
again with `python tools/record-fields.py` and said in the commit."""
from __future__ import annotations

import meshio
import numpy as np
import pytest

import field_cases


def field_differences(actual: meshio.Mesh, expected: meshio.Mesh,
                      case: field_cases.FieldCase) -> list[str]:
    """What differs, one line per field beyond its tolerance (empty when all agree)."""
    if actual.points.shape != expected.points.shape:
        return [f"the mesh changed: {len(actual.points)} vertices, expected {len(expected.points)}"]
    problems = []
    moved = np.abs(actual.points - expected.points).max()
    if moved > case.point_tolerance:
        problems.append(f"vertices moved by up to {moved:.3g} m (tolerance {case.point_tolerance:g})")
    for name, (absolute, relative) in case.tolerances.items():
        pairs = ([(actual.point_data[name], expected.point_data[name])] if name in expected.point_data
                 else list(zip(actual.cell_data[name], expected.cell_data[name])))
        for got, want in pairs:
            excess = np.abs(got - want) - (absolute + relative * np.abs(want))
            if got.shape != want.shape or excess.max() > 0:
                worst = np.abs(got - want).max() if got.shape == want.shape else float("nan")
                problems.append(f"{name}: differs by up to {worst:.3g} (tolerance {absolute:g} + "
                                f"{relative:g} x |value|)")
    return problems


@pytest.mark.parametrize("stage", list(field_cases.CASES))
def test_whole_fields_match_the_committed_ones(tmp_path, stage):
    case = field_cases.CASES[stage]
    expected_path = field_cases.EXPECTED_DIR / f"{stage}.vtu"
    assert expected_path.is_file(), f"{expected_path} missing: run python tools/record-fields.py"
    actual = meshio.read(case.run(tmp_path / stage))
    problems = field_differences(actual, meshio.read(expected_path), case)
    assert not problems, f"{stage}: " + "; ".join(problems)


def test_the_comparison_fails_a_changed_field():
    """The check itself: a field changed by 1e-5 of its value, or one vertex moved, is caught."""
    expected = meshio.read(field_cases.EXPECTED_DIR / "seepage.vtu")
    case = field_cases.CASES["seepage"]
    changed = meshio.Mesh(expected.points.copy(), expected.cells,
                          point_data={k: v.copy() for k, v in expected.point_data.items()})
    assert field_differences(changed, expected, case) == []
    changed.point_data["head"][5] *= 1 + 1e-5
    assert any(p.startswith("head:") for p in field_differences(changed, expected, case))
    changed.point_data["head"][5] = expected.point_data["head"][5]
    changed.points[3, 0] += 1e-6
    assert any("vertices moved" in p for p in field_differences(changed, expected, case))
