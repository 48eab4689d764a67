"""Registers the bundled case files: the repository's ``cases/`` folder, installed with the
package as ``sphframe_cases.bundled`` (see pyproject.toml), so that ``pip install .`` finds them
as an editable install does."""

from __future__ import annotations

import tomllib
from pathlib import Path

from sphframe import hookimpl


def cases_dir() -> Path | None:
    """The folder of the bundled case files: ``bundled/`` next to this module in an installed
    package (see pyproject.toml), or the source tree's ``cases/`` (an editable install)."""
    here = Path(__file__).resolve().parent
    for folder in (here / "bundled", here.parents[1] / "cases"):
        if folder.is_dir():
            return folder
    return None


@hookimpl
def sphframe_register_cases(registry):
    folder = cases_dir()
    if folder is None:
        return
    for path in sorted(folder.glob("*.toml")):
        try:
            doc = tomllib.loads(path.read_text()).get("case", {}).get("description", "")
        except (tomllib.TOMLDecodeError, OSError):
            doc = "(unreadable case file)"
        registry.add(path.stem, path, doc)
