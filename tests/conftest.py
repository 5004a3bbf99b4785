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
