"""Documentation that must stay true to the code."""
from __future__ import annotations

import re

from orchestrator import casedoc, outputs
from orchestrator.case import SCHEMA, load_case

from conftest import ROOT


def test_case_format_page_matches_schema():
    assert casedoc.DOC_PATH.read_text() == casedoc.render(), (
        "docs/case-format.md is stale: run `python -m orchestrator.casedoc`")


def test_outputs_page_matches_the_outputs_table():
    assert outputs.DOC_PATH.read_text() == outputs.render(), (
        "docs/outputs.md is stale: run `python -m orchestrator.outputs`")


def test_template_is_valid_and_mentions_every_key():
    template = ROOT / "templates" / "case.toml"
    load_case(template)
    text = template.read_text()
    for section in SCHEMA.values():
        for sub in [section, *section.subsections.values()]:
            for key in sub.keys:
                assert re.search(rf"^\s*#?\s*{key}\s*=", text, re.M), f"template lacks {key}"


def test_readme_starts_with_the_two_commands():
    head = (ROOT / "README.md").read_text().splitlines()[:6]
    assert any(line.startswith("make demo") for line in head)
    assert any(line.startswith("make test") for line in head)
    assert "make test" in (ROOT / ".ci" / "run").read_text()


def test_every_shipped_case_validates():
    for path in (ROOT / "cases").glob("*/case.toml"):
        load_case(path)
