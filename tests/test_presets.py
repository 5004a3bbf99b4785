"""`slidepm study --preset`: the extremes suite's key axes as studies of shipped cases."""
from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from orchestrator import presets
from orchestrator import studies as study
from orchestrator.case import CaseError, load_case

from conftest import CASES


@pytest.mark.parametrize("name", list(presets.PRESETS))
def test_every_preset_is_a_valid_grid_on_its_case(name):
    """Every combination of the preset's values validates against its shipped case (no run)."""
    preset = presets.get(name)
    path = CASES / preset.case / "case.toml"
    grid = study.parse_vary(presets.vary_texts(preset), path, list(preset.fixed))
    assert grid == preset.vary
    load_case(path, list(preset.fixed))


def test_an_unknown_preset_lists_the_known_ones():
    with pytest.raises(CaseError) as info:
        presets.get("flume-angles")
    text = str(info.value)
    assert "flume-angles" in text and all(name in text for name in presets.PRESETS)


def _slidepm(*args, cwd):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True,
                          text=True, cwd=cwd)


def test_study_without_a_grid_names_the_fix(tmp_path):
    proc = _slidepm("study", "fictive-building", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "--preset" in proc.stderr and "--vary" in proc.stderr


def test_a_preset_study_records_each_run_s_outcome(tmp_path):
    """building-load-steps on a coarse mesh: four structure runs, each with its outcome."""
    proc = _slidepm("study", "--preset", "building-load-steps", "--set", "structure.mesh_size=0.3",
                    "--out", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr + proc.stdout
    out = tmp_path / "fictive-building-study"
    data = json.loads((out / "study.json").read_text())
    assert [r["settings"]["structure.load_steps"] for r in data["runs"]] == [5, 20, 40, 160]
    assert all(r["status"] == "done" and r["outcome"] for r in data["runs"])
    with open(out / "study.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and all(row["outcome"] for row in rows)
    assert "outcome 000: structure:" in proc.stdout and "damage class" in proc.stdout
