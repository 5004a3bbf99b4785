"""The Python API of docs/api.md: its example runs as written."""
from __future__ import annotations

import re

from conftest import CASES, ROOT


def test_the_api_example_of_the_docs_runs(tmp_path):
    text = (ROOT / "docs" / "api.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    exec(compile(code, "docs/api.md", "exec"), {"CASES": CASES, "OUT": tmp_path / "runs"})
    assert (tmp_path / "runs" / "fictive-building" / "report.html").is_file()


def test_slidepm_and_orchestrator_are_the_same_package():
    import orchestrator
    import slidepm

    assert slidepm.__version__ == orchestrator.__version__
    assert callable(slidepm.run) and callable(slidepm.load_case)
