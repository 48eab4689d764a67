"""Checkpoints: the whole run state in one file, written atomically, the last few kept.

A checkpoint is an uncompressed ``.npz`` archive in ``<run>/checkpoints/``:

* ``particles/<field>`` every particle field;
* ``neighbours/at_build`` the positions the neighbour table was last built at (the table
  itself is rebuilt from them on restore, which gives the same table);
* ``plugins/<key>/<name>`` the array entries of each plugin's ``state_dict()``
  (``<key>`` is ``steps.<name>``, ``boundaries.<name>``, ``writers.<name>`` ...);
* ``meta`` one JSON text: the format version, the run state's scalars, the neighbour
  bookkeeping, the non-array entries of the plugins' states and the recorder's state.

When one is taken is set by the case's ``[checkpoint]`` table (simulated and wall-clock
intervals); a run also writes one when it ends, completed or interrupted.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from .fileio import atomic_path

FORMAT = 1
FOLDER = "checkpoints"


class CheckpointError(Exception):
    """A checkpoint cannot be read (missing, truncated, from another format or case)."""


def write(path: Path, arrays: dict, meta: dict) -> int:
    """Write one checkpoint (``arrays`` and ``meta`` from
    :meth:`sphframe.state.RunState.capture`, plus the recorder's state) to ``path``
    atomically; return its size [bytes]."""
    arrays = dict(arrays)
    arrays["meta"] = np.array(json.dumps({"format": FORMAT, **meta}))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
    return path.stat().st_size


def read(path: Path) -> tuple[dict, dict]:
    """(arrays, meta) of a checkpoint; :class:`CheckpointError` if it cannot be used."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(str(arrays.pop("meta")))
    except (OSError, ValueError, KeyError) as e:
        raise CheckpointError(f"{path}: not a readable checkpoint ({e})") from None
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: checkpoint format {meta.get('format')!r}, this "
                              f"sphframe reads format {FORMAT}")
    return arrays, meta


def listing(run_dir: Path) -> list[Path]:
    """The checkpoints of a run, oldest first."""
    folder = Path(run_dir) / FOLDER
    return sorted(folder.glob("checkpoint_*.npz")) if folder.is_dir() else []


class Schedule:
    """When to write checkpoints: every ``interval_s`` of simulated time and/or every
    ``wall_interval_s`` of wall-clock time (0 switches either off), keeping the last ``keep``."""

    def __init__(self, params: dict, run_dir: Path, t_s: float = 0.0):
        self.interval_s = params["interval_s"]
        self.wall_interval_s = params["wall_interval_s"]
        self.keep = params["keep"]
        self.folder = Path(run_dir) / FOLDER
        self.next_t = self._after(t_s)
        self.last_wall = time.monotonic()
        self.written = 0
        self.bytes = 0
        self.write_s = 0.0

    def _after(self, t_s: float) -> float:
        if not self.interval_s:
            return float("inf")
        k = int(t_s / self.interval_s + 1e-9) + 1
        return k * self.interval_s

    def due(self, t_s: float) -> bool:
        """Whether a checkpoint is due after the step that ended at ``t_s`` [s]."""
        if t_s >= self.next_t * (1.0 - 1e-12):
            return True
        return bool(self.wall_interval_s) and (time.monotonic() - self.last_wall
                                               >= self.wall_interval_s)

    def path(self, step: int) -> Path:
        return self.folder / f"checkpoint_{step:09d}.npz"

    def done(self, t_s: float, size: int, seconds: float) -> None:
        """Record a checkpoint written at ``t_s``; delete all but the newest ``keep``."""
        self.next_t = self._after(t_s)
        self.last_wall = time.monotonic()
        self.written += 1
        self.bytes = size
        self.write_s += seconds
        for old in listing(self.folder.parent)[:-self.keep]:
            old.unlink(missing_ok=True)
