"""VTU particle frames (meshio) plus a ParaView ``.pvd`` time-series index."""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import meshio
import numpy as np

from sphframe import Param, Writer, hookimpl
from sphframe.fileio import atomic_path, write_text

#: Fields never written: the start-of-step copies are internal to the time step.
INTERNAL = {"position", "position_n", "velocity_n"}


class VTUWriter(Writer):
    """One ``frames/particles_NNNNN.vtu`` per output time and ``particles.pvd`` indexing them.

    Point fields: ``velocity`` (3 components; z = 0 in 2-D), ``pressure`` [Pa], ``density``
    [kg/m^3], ``kind`` (0 fluid, 1 wall, 2 dummy), ``id``, and every scalar or vector field that
    plugins declared (e.g. ``free_surface``, ``shear_rate``), unless listed in ``exclude``.
    """

    params = {
        "exclude": Param([], "particle fields not to write", list, item=str),
        "binary": Param(True, "compressed binary arrays (false: ASCII, for debugging)", bool),
    }

    def __init__(self, *, params, ctx, out_dir):
        super().__init__(params=params, ctx=ctx, out_dir=out_dir)
        self.frames_dir = self.out_dir / "frames"
        self.entries: list[tuple[float, str]] = []

    def _point_data(self, p):
        data = {}
        for name, arr in p.fields.items():
            if name in INTERNAL or name in self.p["exclude"]:
                continue
            if arr.ndim == 1:
                data[name] = arr
            elif arr.ndim == 2 and arr.shape[1] == p.dim:
                v = np.zeros((p.n, 3))
                v[:, : p.dim] = arr
                data[name] = v
        return data

    def write(self, p, t, step, label=None):
        if not self.p["exclude"] is None:
            unknown = [f for f in self.p["exclude"] if f not in p.fields]
            if unknown:
                raise KeyError(f"writers.vtu.exclude names unknown fields {unknown}; "
                               f"fields: {', '.join(p.fields)}")
        pts = np.zeros((p.n, 3))
        pts[:, : p.dim] = p.position
        mesh = meshio.Mesh(pts, [("vertex", np.arange(p.n).reshape(-1, 1))],
                           point_data=self._point_data(p))
        name = f"particles_{label}.vtu" if label else f"particles_{len(self.entries):05d}.vtu"
        path = self.frames_dir / name
        with atomic_path(path) as tmp:
            meshio.write(tmp, mesh, file_format="vtu", binary=self.p["binary"])
        if not self.entries or t > self.entries[-1][0] or label:
            self.entries.append((float(t), f"frames/{name}"))
        self._write_pvd()

    def _write_pvd(self):
        rows = "\n".join(f'    <DataSet timestep="{t:.9g}" part="0" file={quoteattr(f)}/>'
                         for t, f in self.entries)
        write_text(self.out_dir / "particles.pvd",
                   '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                   f"  <Collection>\n{rows}\n  </Collection>\n</VTKFile>\n")


@hookimpl
def sphframe_register_writers(registry):
    registry.add("vtu", VTUWriter)
