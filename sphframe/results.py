"""Reading a run back: :func:`open_run` gives a results folder's frames as a pyvista time
series, its gauges as an ``xarray.Dataset``, its summary and its resolved case.

    >>> run = sphframe.open_run("results/regular_waves")
    >>> mesh = run.frame(5.0)                  # the frame nearest t = 5 s (pyvista)
    >>> p = run.field("pressure", 5.0, kind="fluid")
    >>> run.gauges.eta.sel(gauge="x7").plot()
"""

from __future__ import annotations

import json
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .errors import CaseError
from .particles import KIND_NAMES


class Run:
    """A results folder written by ``sphframe run`` (see :func:`open_run`)."""

    def __init__(self, folder: Path):
        self.folder = folder
        self._gauges = None

    @property
    def times(self) -> np.ndarray:
        """The frames' times [s], increasing."""
        return np.array([t for t, _ in self._frames()])

    def _frames(self):
        index = self.folder / "particles.pvd"
        if not index.is_file():
            raise CaseError(str(index), None, "no frames: the run had no output.writers = "
                                              "[\"vtu\"] (or wrote none yet)")
        rows = [(float(d.get("timestep")), self.folder / d.get("file"))
                for d in ET.parse(index).getroot().iter("DataSet")]
        return sorted(rows)

    def frame(self, t_s: float | None = None):
        """The frame nearest ``t_s`` [s] (the last without it) as a
        ``pyvista.UnstructuredGrid`` of points with every field as point data, and its time
        in ``field_data["time_s"]``."""
        import pyvista as pv

        frames = self._frames()
        k = len(frames) - 1 if t_s is None else int(np.argmin([abs(t - t_s) for t, _ in frames]))
        t, path = frames[k]
        mesh = pv.read(path)
        mesh.field_data["time_s"] = np.array([t])
        return mesh

    def field(self, name: str, t_s: float | None = None, kind: str | None = None) -> np.ndarray:
        """A point field of the frame nearest ``t_s`` as an array; ``kind`` (``"fluid"``,
        ``"wall"``, ``"dummy"``) keeps those particles only. ``"position"`` gives the points."""
        mesh = self.frame(t_s)
        values = np.asarray(mesh.points if name == "position" else mesh.point_data[name])
        if kind is None:
            return values
        codes = {v: k for k, v in KIND_NAMES.items()}
        if kind not in codes:
            raise ValueError(f"kind {kind!r}: one of {', '.join(codes)}")
        return values[np.asarray(mesh.point_data["kind"]) == codes[kind]]

    def select(self, kind: str, t_s: float | None = None):
        """The particles of one ``kind`` of the frame nearest ``t_s``, as a pyvista mesh."""
        mesh = self.frame(t_s)
        codes = {v: k for k, v in KIND_NAMES.items()}
        return mesh.extract_points(np.asarray(mesh.point_data["kind"]) == codes[kind],
                                   adjacent_cells=False)

    @property
    def gauges(self):
        """``gauges.nc`` as an ``xarray.Dataset`` (opened once, lazily)."""
        import xarray as xr

        if self._gauges is None:
            path = self.folder / "gauges.nc"
            if not path.is_file():
                raise CaseError(str(path), None, "no gauge record: the case has no "
                                                 "[gauges.<name>] tables (or the run wrote "
                                                 "none yet)")
            try:
                self._gauges = xr.open_dataset(path)
            except (OSError, ValueError) as e:
                raise CaseError(str(path), None, f"cannot read it: {e}") from None
        return self._gauges

    @property
    def summary(self) -> dict:
        """``summary.json``."""
        return json.loads((self.folder / "summary.json").read_text())

    @property
    def case(self) -> dict:
        """The resolved case (``case.toml``)."""
        return tomllib.loads((self.folder / "case.toml").read_text())

    def close(self) -> None:
        if self._gauges is not None:
            self._gauges.close()
            self._gauges = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_run(folder) -> Run:
    """Open a results folder written by ``sphframe run`` (a CaseError if it is none)."""
    d = Path(folder)
    if not (d / "case.toml").is_file():
        raise CaseError(str(d), None, "no results folder (no case.toml): write one with "
                                      "`sphframe run`")
    return Run(d)
