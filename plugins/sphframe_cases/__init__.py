"""Registers the case files bundled in the repository's ``cases/`` folder."""

from __future__ import annotations

import tomllib
from pathlib import Path

from sphframe import hookimpl

CASES_DIR = Path(__file__).resolve().parents[2] / "cases"


@hookimpl
def sphframe_register_cases(registry):
    if not CASES_DIR.is_dir():
        return
    for path in sorted(CASES_DIR.glob("*.toml")):
        try:
            doc = tomllib.loads(path.read_text()).get("case", {}).get("description", "")
        except (tomllib.TOMLDecodeError, OSError):
            doc = "(unreadable case file)"
        registry.add(path.stem, path, doc)
