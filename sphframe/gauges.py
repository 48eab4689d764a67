"""The gauge record: every gauge of the case (``[gauges.<name>]``) and every boundary's own
numbers (a paddle's position), sampled after each step, interpolated linearly in time to
uniform sampling times and appended to ``gauges.nc``.

``gauges.nc`` is a netCDF file in the classic 64-bit-offset format, readable with
``xarray.open_dataset``: an unlimited dimension ``time`` (coordinate ``time`` [s]); one
dimension per kind of gauge (``gauge``, ``probe``, ...) whose coordinate holds the gauges'
table names, with their coordinates (``gauge_x`` [m] ...); the variables over
``(time, <kind>)`` (``eta`` [m], ``pressure`` [Pa] ...); boundary variables over ``time``
(``paddle_x`` [m]). Every variable has CF ``units`` (UDUNITS-2 strings, "1" for a
dimensionless number) and a ``long_name``, except that the name variables, strings, have no
``units``; a gauge or boundary that declares none gets them from its name's suffix
(:func:`name_units`). The global attributes hold the resolved case and the sphframe
version. Records are appended and the file synced every ``output.gauge_flush_every``
samples, at every checkpoint and at the end: the classic format's record count is written on
each sync, so a run killed between syncs leaves a file that reads up to its last one. A
resumed run drops the records after its checkpoint.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

FILE = "gauges.nc"

#: the units of a quantity named with sphframe's unit suffix (``dx_m``, ``mu_Pa_s``,
#: ``rate_1_s`` ...), as UDUNITS-2 strings (what CF readers and ``cf_units`` parse), tried
#: in this order (``_m_s`` before ``_s``)
UNIT_SUFFIXES = (
    ("_per_s", "s-1"), ("_1_s", "s-1"), ("_m2_s", "m2 s-1"), ("_m_s2", "m s-2"),
    ("_m_s", "m s-1"), ("_kg_m3", "kg m-3"), ("_Pa_s", "Pa s"), ("_Pa", "Pa"),
    ("_bytes", "byte"), ("_gib", "1073741824 byte"), ("_J", "J"), ("_kg", "kg"),
    ("_s", "s"), ("_m", "m"),
)
#: suffixes whose unit UDUNITS-2 cannot write (a non-integer power): no ``units``, this text
#: as the variable's ``comment``
UNWRITABLE_UNITS = {"_Pa_sn": "units: Pa s^n, n the power-law index (rheology.n); UDUNITS "
                              "cannot write a non-integer power, so there is no units attribute"}


def _leaf_name(name: str) -> str:
    """The last part of a dotted name without list indices (``fluid.blocks[0].hi_m`` ->
    ``hi_m``)."""
    return re.sub(r"\[\d+\]", "", str(name)).split(".")[-1]


def name_units(name: str, numeric: bool = True) -> str | None:
    """The CF ``units`` of a quantity by the suffix of its (dotted) name's last part, the
    convention of the case keys and ``summary.json`` (:data:`UNIT_SUFFIXES`): ``dx_m`` "m",
    ``vmax_m_s`` "m s-1", ``particle_steps_per_s`` "s-1", a ratio ``..._over_dx`` "1".
    A number whose name has no unit suffix (a count, an index, a ratio) is "1"; a value that
    is not a number (a string, a label) has no units, None, and so has a name with a suffix of
    :data:`UNWRITABLE_UNITS` (``K_Pa_sn``)."""
    if not numeric:
        return None
    leaf = _leaf_name(name)
    if re.search(r"_over_[A-Za-z0-9]+$", leaf):
        return "1"
    if any(leaf.endswith(s) for s in UNWRITABLE_UNITS):
        return None
    for suffix, unit in UNIT_SUFFIXES:
        if leaf.endswith(suffix):
            return unit
    return "1"


def cf_attrs(name: str, attrs: dict | None, what: str, numeric: bool = True) -> dict:
    """``attrs`` with a ``long_name`` (default: ``name`` and ``what``) and, for a number,
    ``units`` (default: :func:`name_units`, or a ``comment`` saying why there are none)."""
    out = dict(attrs or {})
    if not str(out.get("long_name", "")).strip():
        out["long_name"] = f"{name} ({what})"
    if numeric and "units" not in out:
        unit = name_units(name)
        if unit is not None:
            out["units"] = unit
        else:
            out.setdefault("comment", next(
                (t for s, t in UNWRITABLE_UNITS.items() if _leaf_name(name).endswith(s)),
                "no units"))
    return out


class GaugeRecord:
    """Samples ``sim``'s gauges and boundaries and writes ``out_dir/gauges.nc``."""

    def __init__(self, sim, gauges: list, out_dir: Path, resume: dict | None = None):
        self.sim = sim
        self.gauges = gauges
        self.path = Path(out_dir) / FILE
        oc = sim.case["output"]
        self.interval = oc["gauge_interval_s"]
        self.flush_every = oc["gauge_flush_every"]
        # the columns: (variable, dimension or None, gauge or boundary, index in its sample)
        self.columns = []
        self.kinds = {}      # dimension -> [gauges]
        for g in gauges:
            self.kinds.setdefault(g.dimension, []).append(g)
        for dim, members in self.kinds.items():
            for var in members[0].variables:
                for g in members:
                    self.columns.append((var, dim, g, list(g.variables).index(var)))
        self.boundary_vars = []   # (variable, boundary, key)
        seen = set()
        for b in sim.boundaries.items:
            for key in b.gauge_values():
                var = key if key not in seen else f"{key}_{b.name}"
                seen.add(var)
                self.boundary_vars.append((var, b, key))
        self.enabled = bool(self.columns or self.boundary_vars)
        self.n_values = len(self.columns) + len(self.boundary_vars)
        # each gauge's sample goes to these columns (sample index, column)
        self._slots = [(g, [(k, n) for n, (_, _, h, k) in enumerate(self.columns) if h is g])
                       for g in gauges]
        # the last two steps' values, swapped (no allocation in the time loop), and the rows
        # not yet written (t, values): flushed before they overflow
        self._ends = np.zeros((2, self.n_values))
        self._end = 0
        self._rows = np.zeros((self.flush_every + 16, self.n_values + 1))
        self.n_pending = 0
        self.written = 0        # records in the file
        self.next_k = 0         # index of the next sampling time
        self.prev = None        # (t, values) of the last step
        self._nc = None
        if resume is not None and self.enabled:
            self._truncate(int(resume["written"]))
            self.next_k = int(resume["next_k"])
            self._ends[self._end] = np.asarray(resume["prev_values"], float)
            self.prev = (float(resume["prev_t"]), self._ends[self._end])

    # ------------------------------------------------------------------ sampling
    def _values(self) -> np.ndarray:
        """This step's values, in the buffer the last step's are not in."""
        p, nbrs = self.sim.particles, self.sim.nbrs
        self._end = 1 - self._end
        out = self._ends[self._end]
        for g, slots in self._slots:
            sample = g.sample(p, nbrs)
            for k, n in slots:
                out[n] = sample[k]
        for n, (_, b, key) in enumerate(self.boundary_vars):
            out[len(self.columns) + n] = b.gauge_values()[key][0]
        return out

    def start(self) -> None:
        """Create the file (a new run) and take the sample at the start time."""
        if not self.enabled:
            return
        if self.prev is None:   # a new run, not a resumed one
            self._create()
            t = self.sim.t
            values = self._values()
            self.prev = (t, values)
            self.next_k = int(math.floor(t / self.interval + 1e-9))
            self._emit(t, values)
        else:
            self._open()

    def step(self) -> None:
        """After a step: the samples whose times it crossed, interpolated from its ends."""
        if not self.enabled:
            return
        t1, v1 = self.sim.t, self._values()
        self._emit(t1, v1)
        if self.n_pending >= self.flush_every:
            self.flush()

    def _emit(self, t1, v1):
        t0, v0 = self.prev
        while True:
            ts = self.next_k * self.interval
            if ts > t1 + 1e-9 * max(1.0, abs(t1)):
                break
            w = 0.0 if t1 <= t0 else min(max((ts - t0) / (t1 - t0), 0.0), 1.0)
            if self.n_pending == self._rows.shape[0]:
                self.flush()
            row = self._rows[self.n_pending]
            row[0] = ts
            np.subtract(v1, v0, out=row[1:])
            row[1:] *= w
            row[1:] += v0
            self.n_pending += 1
            self.next_k += 1
        self.prev = (t1, v1)

    # ------------------------------------------------------------------ the file
    def _create(self):
        import netCDF4

        from . import __version__
        from .case import to_toml

        tmp = self.path.with_name(f".{self.path.name}.tmp")
        nc = netCDF4.Dataset(tmp, "w", format="NETCDF3_64BIT_OFFSET")
        nc.title = f"sphframe gauges: {self.sim.case['case']['name']}"
        nc.Conventions = "CF-1.8"
        nc.sphframe_version = __version__
        nc.case = to_toml(self.sim.case)
        nc.createDimension("time", None)
        t = nc.createVariable("time", "f8", ("time",))
        t.units, t.long_name, t.standard_name = "s", "simulated time", "time"
        for dim, members in self.kinds.items():
            nc.createDimension(dim, len(members))
            width = max(len(g.name) for g in members)
            nc.createDimension(f"{dim}_name_length", width)
            names = nc.createVariable(dim, "S1", (dim, f"{dim}_name_length"))
            # a string: a long_name and no units (CF gives labels none)
            names.long_name = f"{dim} name (its case-file table)"
            names._Encoding = "utf-8"
            names[:] = netCDF4.stringtochar(np.array([g.name for g in members], f"S{width}"))
            what = f"{dim} of type {type(members[0]).__name__}"
            for cname, (_, attrs) in members[0].coords().items():
                c = nc.createVariable(cname, "f8", (dim,))
                c.setncatts(cf_attrs(cname, attrs, what))
                c[:] = [g.coords()[cname][0] for g in members]
            for var, attrs in members[0].variables.items():
                v = nc.createVariable(var, "f8", ("time", dim), fill_value=np.nan)
                v.setncatts(cf_attrs(var, attrs, what))
                v.coordinates = " ".join(members[0].coords())
        for var, b, key in self.boundary_vars:
            v = nc.createVariable(var, "f8", ("time",), fill_value=np.nan)
            v.setncatts(cf_attrs(var, b.gauge_values()[key][1], f"boundary {b.name}"))
        nc.close()
        os.replace(tmp, self.path)
        self._open()

    def _open(self):
        import netCDF4

        self._nc = netCDF4.Dataset(self.path, "a")
        self.written = len(self._nc.dimensions["time"])

    def flush(self) -> None:
        """Append the pending records and sync the file."""
        if not self.enabled or self._nc is None or not self.n_pending:
            return
        nc, n0 = self._nc, self.written
        n1 = n0 + self.n_pending
        values = self._rows[:self.n_pending, 1:]
        nc["time"][n0:n1] = self._rows[:self.n_pending, 0]
        by_var = {}
        for n, (var, dim, g, _) in enumerate(self.columns):
            by_var.setdefault(var, []).append(n)
        for var, cols in by_var.items():
            nc[var][n0:n1, :] = values[:, cols]
        for n, (var, _, _) in enumerate(self.boundary_vars):
            nc[var][n0:n1] = values[:, len(self.columns) + n]
        nc.sync()
        self.written = n1
        self.n_pending = 0

    def _truncate(self, n: int) -> None:
        """Keep the first ``n`` records (a resumed run rewrites what came after)."""
        import netCDF4

        if not self.path.exists():
            raise FileNotFoundError(f"{self.path} (the gauges of the run being resumed)")
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        with netCDF4.Dataset(self.path) as src, \
                netCDF4.Dataset(tmp, "w", format="NETCDF3_64BIT_OFFSET") as dst:
            dst.setncatts({k: src.getncattr(k) for k in src.ncattrs()})
            for name, d in src.dimensions.items():
                dst.createDimension(name, None if d.isunlimited() else len(d))
            for name, v in src.variables.items():
                fill = v.getncattr("_FillValue") if "_FillValue" in v.ncattrs() else None
                out = dst.createVariable(name, v.dtype if v.dtype != "S1" else "S1",
                                         v.dimensions, fill_value=fill)
                out.setncatts({k: v.getncattr(k) for k in v.ncattrs() if k != "_FillValue"})
                v.set_auto_mask(False)
                v.set_auto_chartostring(False)
                out.set_auto_chartostring(False)
                if v.dimensions and v.dimensions[0] == "time":
                    out[:n] = v[:n]
                else:
                    out[:] = v[:]
        os.replace(tmp, self.path)

    def state_dict(self) -> dict:
        """For a checkpoint: everything sampled so far is written first."""
        if not self.enabled:
            return {}
        self.flush()
        t, v = self.prev
        return {"written": self.written, "next_k": self.next_k, "prev_t": t,
                "prev_values": [float(x) for x in v]}

    def close(self) -> None:
        if self._nc is not None:
            self.flush()
            self._nc.close()
            self._nc = None
