"""What every stage shares: its run folder, its result, its timings."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class StageResult:
    """One stage's figures (from its result.json plus what Python derived) and timings [s]."""

    stage: str
    folder: Path
    figures: dict[str, Any]
    timings: dict[str, float] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)  # role -> file name in folder
    warnings: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {"stage": self.stage, "folder": str(self.folder), "figures": self.figures,
                "timings": self.timings, "files": self.files, "warnings": self.warnings}


def read_result_json(folder: Path) -> dict[str, Any]:
    """The result.json a FreeFEM script wrote (never the log)."""
    path = Path(folder) / "result.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} was not written: the script ended before its results")
    return json.loads(path.read_text())
