#!/usr/bin/env python3
"""Record the expected fields of tests/test_field_regression.py again: runs each small case of
tests/field_cases.py and copies its .vtu to tests/data/fields/<stage>.vtu. Say in the commit
what changed and why.

    python tools/record-fields.py [STAGE ...]
"""
from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import field_cases  # noqa: E402


def main(argv: list[str]) -> int:
    stages = argv or list(field_cases.CASES)
    field_cases.EXPECTED_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for stage in stages:
            vtu = field_cases.CASES[stage].run(Path(tmp) / stage)
            target = field_cases.EXPECTED_DIR / f"{stage}.vtu"
            shutil.copy(vtu, target)
            print(f"{stage}: {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
