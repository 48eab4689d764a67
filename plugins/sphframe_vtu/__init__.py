"""VTU particle frames (meshio) plus a ParaView ``.pvd`` time-series index.

``particles.pvd`` lists the frames at their output times. The state before a step that went
bad is a frame of its own, ``frames/particles_last_good.vtu``, indexed by its own
``particles_last_good.pvd`` at its own time and marked by the point field ``last_good`` = 1,
so ParaView never hides it behind, or mistakes it for, an ordinary frame.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import meshio
import numpy as np

from sphframe import CaseError, Param, Writer, hookimpl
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
        "binary": Param(True, "binary arrays (false: ASCII, for debugging)", bool),
        "compression": Param("zlib", "binary arrays compressed with zlib (about half the size; "
                             "about 40 ms a frame of 8 500 particles) or 'none' (5 ms)", str,
                             choices=("zlib", "none")),
        "basename": Param("particles", "file names: frames/<basename>_NNNNN.vtu indexed by "
                          "<basename>.pvd (give each of several VTU writers its own)", str),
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

    def setup(self, p):
        unknown = [f for f in self.p["exclude"] if f not in p.fields]
        if unknown:
            raise CaseError(self.ctx.source, f"writers.{getattr(self, 'name', 'vtu')}.exclude",
                            f"value {self.p['exclude']!r} names fields this case does not "
                            f"have: {', '.join(map(repr, unknown))}; its fields: "
                            f"{', '.join(f for f in p.fields if f not in INTERNAL)}")

    def write(self, p, t, step, label=None):
        pts = np.zeros((p.n, 3))
        pts[:, : p.dim] = p.position
        data = self._point_data(p)
        if label:
            data[label] = np.ones(p.n)
        mesh = meshio.Mesh(pts, [("vertex", np.arange(p.n).reshape(-1, 1))], point_data=data)
        base = self.p["basename"]
        name = f"{base}_{label}.vtu" if label else f"{base}_{len(self.entries):05d}.vtu"
        path = self.frames_dir / name
        with atomic_path(path) as tmp:
            meshio.write(tmp, mesh, file_format="vtu", binary=self.p["binary"],
                         compression=None if self.p["compression"] == "none" else "zlib")
        if label:
            self._write_pvd(f"{base}_{label}.pvd", [(float(t), f"frames/{name}")])
            return
        if not self.entries or t > self.entries[-1][0]:
            self.entries.append((float(t), f"frames/{name}"))
        self._write_pvd(f"{base}.pvd", self.entries)

    def _write_pvd(self, name, entries):
        rows = "\n".join(f'    <DataSet timestep="{t:.9g}" part="0" file={quoteattr(f)}/>'
                         for t, f in entries)
        write_text(self.out_dir / name,
                   '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                   f"  <Collection>\n{rows}\n  </Collection>\n</VTKFile>\n")

    def state_dict(self):
        return {"times_s": [t for t, _ in self.entries], "files": [f for _, f in self.entries]}

    def load_state_dict(self, state):
        self.entries = list(zip(map(float, state["times_s"]), state["files"]))
        keep = {self.out_dir / f for f in state["files"]}
        # frames the interrupted run wrote after its checkpoint are written again
        for f in self.frames_dir.glob(f"{self.p['basename']}_[0-9]*.vtu"):
            if f not in keep:
                f.unlink()
        self._write_pvd(f"{self.p['basename']}.pvd", self.entries)


@hookimpl
def sphframe_register_writers(registry):
    registry.add("vtu", VTUWriter)
