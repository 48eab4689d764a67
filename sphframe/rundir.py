"""Results folders: sphframe marks the folders it writes, and never mixes two runs in one.

A run writes into a folder that is new or empty. A folder holding an earlier run (it has the
marker file :data:`MARKER`) is refused unless the run is told to ``overwrite`` it (it is
cleared first) or to ``resume`` it. A non-empty folder without the marker is never cleared:
it is not sphframe's to delete.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from .errors import CaseError
from .fileio import write_text

MARKER = ".sphframe-run"


def is_run(folder: Path) -> bool:
    """Whether ``folder`` was written by ``sphframe run``."""
    return (Path(folder) / MARKER).is_file()


def check(folder: Path, source: str, overwrite: bool = False) -> bool:
    """Whether a new run may write into ``folder``, without touching it: ``False`` if it is
    free (absent or empty), ``True`` if it holds an earlier run that ``overwrite`` lets the
    run clear; a :class:`CaseError` on ``output.dir`` naming the choices if it is refused."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise CaseError(source, "output.dir", f"value {str(folder)!r} is a file, not a folder")
    if not (folder.is_dir() and any(folder.iterdir())):
        return False
    if not is_run(folder):
        raise CaseError(source, "output.dir",
                        f"value {str(folder)!r}: the folder is not empty and was not "
                        "written by sphframe; choose another folder (--out), sphframe "
                        "will not clear it")
    if not overwrite:
        raise CaseError(source, "output.dir",
                        f"value {str(folder)!r} holds an earlier run; use --overwrite to "
                        f"replace it (overwrite=True in Python), --resume {folder} to "
                        "continue it, or --out for another folder")
    return True


def claim(folder: Path, source: str, overwrite: bool = False, case_name: str = "") -> None:
    """Make ``folder`` ready for a new run: create it, or clear an earlier run's folder when
    ``overwrite``; refuse (a :class:`CaseError` on ``output.dir``, see :func:`check`) a
    folder in use. Call it only once the case is valid in full: a refused case must leave
    no folder behind."""
    folder = Path(folder)
    if check(folder, source, overwrite):
        clear(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        write_text(folder / MARKER, json.dumps({"written_by": "sphframe run",
                                                "case": case_name}) + "\n")
    except OSError as e:
        raise CaseError(source, "output.dir", f"value {str(folder)!r}: cannot write there: "
                        f"{e.strerror or e}") from None


def clear(folder: Path) -> None:
    """Delete the contents of a folder sphframe owns, a run's or a sweep's (the folder
    itself stays; a link inside is removed, not followed)."""
    for entry in folder.iterdir():
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()
