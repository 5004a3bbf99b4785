"""Where SLIDE-PM's own files are: its FreeFEM scripts, templates and shipped cases.

In a checkout they sit beside the package (`freefem_scripts/`, `templates/`, `cases/`); in an
installed wheel they are package data inside it (pyproject.toml maps them there). The compiled
plugins are built where the package can write, else in the user's cache.
"""
from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    for candidate in (PACKAGE_DIR / name, PACKAGE_DIR.parent / name,
                      PACKAGE_DIR.parent / "slidepm" / name):
        if candidate.is_dir():
            return candidate
    return PACKAGE_DIR / name


SCRIPTS_DIR = _data_dir("freefem_scripts")
TEMPLATES_DIR = _data_dir("templates")
CASES_DIR = _data_dir("cases")


def plugin_build_dir() -> Path:
    """The folder the compiled plugins go to: plugins/build/ when writable (a checkout), else
    $XDG_CACHE_HOME/slidepm/plugins (an installed package)."""
    local = SCRIPTS_DIR / "plugins" / "build"
    try:
        local.mkdir(parents=True, exist_ok=True)
        if os.access(local, os.W_OK):
            return local
    except OSError:
        pass
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "slidepm" / "plugins"
    cache.mkdir(parents=True, exist_ok=True)
    return cache
