#!/usr/bin/env python3
"""Re-run reference cases and record their current values in cases/NAME/reference.json.

    .venv/bin/python tools/record-reference.py flume-45 demo-scene ...

Keeps each quantity's tolerances and the file's note and flags; prints old -> new for every
quantity, so the commit that changes a reference can say how far each value moved and why.
Re-record only after a deliberate change of a solver or of a case, never to make a failing
regression test pass without knowing why it failed.
"""
from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.case import load_case  # noqa: E402
from orchestrator.pipeline import run_case  # noqa: E402


def record(name: str) -> None:
    path = ROOT / "cases" / name / "reference.json"
    expected = json.loads(path.read_text())
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_case(load_case(ROOT / "cases" / name / "case.toml"), Path(tmp),
                           echo=lambda _: None, make_figures=False)
    for row in expected["quantities"]:
        stage, key = row["quantity"].split(".", 1)
        value = summary["stages"][stage]["figures"].get(key)
        if value is None:
            raise SystemExit(f"{name}: {row['quantity']} is not in the run's figures")
        print(f"{name}: {row['quantity']}: {row['value']!r} -> {value!r}")
        row["value"] = value
    path.write_text(json.dumps(expected, indent=2) + "\n")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    for case_name in sys.argv[1:]:
        record(case_name)
