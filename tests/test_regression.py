"""Reference cases against their committed expected values (cases/*/reference.json), quantity by
quantity with absolute and relative tolerances (|value - expected| <= abs + rel * |expected|)."""
from __future__ import annotations

import json

import pytest

from orchestrator.case import load_case
from orchestrator.pipeline import run_case

from conftest import CASES

def _param(path):
    slow = json.loads(path.read_text()).get("slow", False)
    return pytest.param(path.parent.name, marks=[pytest.mark.slow] if slow else [])


REFERENCE_CASES = [_param(p) for p in sorted(CASES.glob("*/reference.json"))]


@pytest.mark.parametrize("name", REFERENCE_CASES)
def test_reference_case(name, tmp_path):
    expected = json.loads((CASES / name / "reference.json").read_text())
    case = load_case(CASES / name / "case.toml")
    summary = run_case(case, tmp_path, echo=lambda _: None, make_figures=False)
    failures = []
    for row in expected["quantities"]:
        stage, key = row["quantity"].split(".", 1)
        value = summary["stages"][stage]["figures"].get(key)
        allowed = row["abs_tolerance"] + row["rel_tolerance"] * abs(row["value"])
        if value is None or abs(value - row["value"]) > allowed:
            failures.append(f"{row['quantity']}: {value} vs {row['value']} (allowed {allowed:g})")
    assert not failures, failures
