"""Parameter sweeps: one case run many times with other values of some of its keys, on Dask.

A sweep is the Cartesian product of the values given for each varied key, or, zipped, the
values taken side by side. Every member is an ordinary run (:func:`sphframe.run`) in its own
folder ``OUT/members/NNN_<key=value ...>`` with its own checkpoints, executed as one Dask task:
on a local cluster of this machine's cores by default, or on an existing ``dask.distributed``
cluster when given its scheduler's address. Nothing here knows any physics: a member is the
case, a few dotted keys set, and a folder.

* A member whose worker is lost is run again by Dask (up to the scheduler's
  ``distributed.scheduler.allowed-failures``); it finds its folder and resumes from the newest
  checkpoint (:func:`sphframe.resume`) rather than starting again. Running the same sweep
  again in the same folder reuses the completed members and resumes the interrupted ones.
* A member that fails (its run blows up, a plugin raises, its values are invalid) is recorded
  with its error; the others go on.
* At the end every member's ``summary.json`` and ``gauges.nc`` are gathered into
  ``OUT/sweep.nc`` (:func:`gather`): one dimension per varied key, named by the dotted key,
  with the values as its coordinate, and the members' ``status`` and ``error`` on those
  dimensions. Every variable and coordinate has a ``long_name`` and, if it is a number, CF
  ``units`` (UDUNITS-2): a varied key's and a summary number's from its name's suffix
  (``particles.dx_m`` "m", ``particle_steps_per_s`` "s-1", no suffix "1";
  :func:`sphframe.gauges.name_units`), ``fluid_mass`` "kg m-1" in 2-D. The summary's integers
  (counts) are int64, with :data:`INT_FILL` as ``_FillValue`` where a member never reported.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from .case import toml_value, parse_value
from .errors import CaseError
from .fileio import atomic_path, write_json
from .folderlock import FolderLock
from .rundir import clear
from .threads import usable_cores

#: the folder of the members, under the sweep's folder
MEMBERS = "members"
LOCK_SUFFIX = ".lock"   # beside each member folder, which a fresh run clears
#: the sweep's plan, written before anything runs: what a rerun must match to reuse members
PLAN = "sweep.json"
#: the gathered records
GATHERED = "sweep.nc"
#: member statuses besides a run's own (completed, aborted, failed, interrupted)
INVALID, LOST = "invalid", "lost"


# ------------------------------------------------------------------ the plan
def parse_values(text: str, key: str = "--vary") -> list:
    """The values of ``--vary KEY=V1,V2,...``: each in TOML syntax where it parses (numbers,
    ``true``, quoted strings, ``[lists]``), else the bare text. Raises :class:`CaseError` if
    there is none."""
    whole = parse_value(f"[{text}]")
    if isinstance(whole, list):
        values = whole
    else:   # bare words: split at the commas outside brackets and quotes
        values, depth, quote, start = [], 0, "", 0
        for i, ch in enumerate(text + ","):
            if quote:
                quote = "" if ch == quote else quote
            elif ch in "\"'":
                quote = ch
            elif ch in "[{":
                depth += 1
            elif ch in "]}":
                depth -= 1
            elif ch == "," and depth == 0:
                values.append(parse_value(text[start:i].strip()))
                start = i + 1
    if not values or any(v == "" for v in values):
        raise CaseError(key, None, f"{text!r} is not a list of values V1,V2,... "
                                   "(e.g. --vary particles.dx_m=0.02,0.01)")
    return values


def _leaf(key: str) -> str:
    return re.sub(r"\[\d+\]", "", key.split(".")[-1]) + "".join(re.findall(r"\[\d+\]", key))


def _text(value) -> str:
    try:
        return toml_value(value)
    except TypeError:
        return repr(value)


@dataclass(frozen=True)
class Member:
    """One run of a sweep: its ``index`` along the sweep's dimensions, the ``values`` of the
    varied keys (dotted key -> value) and its ``folder`` name under ``OUT/members``."""

    index: tuple
    values: dict
    folder: str


@dataclass
class Plan:
    """The members of a sweep. ``dims`` are the dataset's dimensions (one per varied key; a
    zipped sweep has one, named by its first key, the others its coordinates), ``coords``
    each varied key's values."""

    keys: list
    coords: dict
    zipped: bool
    dims: list = field(init=False)
    members: list = field(init=False)

    def __post_init__(self):
        if not self.keys:
            raise CaseError("--vary", None, "a sweep needs at least one --vary KEY=V1,V2,...")
        if len(set(self.keys)) != len(self.keys):
            raise CaseError("--vary", None, f"a key is varied twice: {', '.join(self.keys)}")
        lengths = [len(self.coords[k]) for k in self.keys]
        if self.zipped and len(set(lengths)) != 1:
            raise CaseError("--zip", None, "zipped keys need as many values each; got "
                            + ", ".join(f"{k}: {n}" for k, n in zip(self.keys, lengths)))
        for k in self.keys:
            texts = [_text(v) for v in self.coords[k]]
            if len(set(texts)) != len(texts):
                raise CaseError("--vary", k, f"a value is given twice: {', '.join(texts)}")
        if self.zipped:
            self.dims = [self.keys[0]]
            combos = [((i,), {k: self.coords[k][i] for k in self.keys})
                      for i in range(lengths[0])]
        else:
            self.dims = list(self.keys)
            combos = [(idx, {k: self.coords[k][i] for k, i in zip(self.keys, idx)})
                      for idx in itertools.product(*(range(n) for n in lengths))]
        self.members = []
        for n, (idx, values) in enumerate(combos):
            name = "_".join(f"{_leaf(k)}={v if isinstance(v, str) else _text(v)}"
                            for k, v in values.items())
            name = re.sub(r"[^A-Za-z0-9._=+\-\[\]]+", "-", name)[:80]
            self.members.append(Member(idx, values, f"{n:03d}_{name}"))

    def as_dict(self) -> dict:
        return {"keys": self.keys, "zipped": self.zipped,
                "values": {k: list(self.coords[k]) for k in self.keys}}


def plan(vary: Mapping[str, Sequence], zipped: bool = False) -> Plan:
    """The :class:`Plan` of ``vary`` (dotted key -> values), a Cartesian product unless
    ``zipped``. Raises :class:`CaseError` for an empty or inconsistent ``vary``."""
    if not isinstance(vary, Mapping):
        raise CaseError("vary", None, "a mapping of dotted case keys to lists of values, "
                                      "e.g. {'particles.dx_m': [0.02, 0.01]}")
    coords = {}
    for k, v in vary.items():
        if isinstance(v, (str, bytes, Mapping)) or not hasattr(v, "__iter__"):
            raise CaseError("vary", k, f"value {v!r}: give a non-empty list of values")
        # numpy arrays and scalars (np.linspace ...) as plain Python values
        values = [x.item() if hasattr(x, "item") and not isinstance(x, (list, dict)) else x
                  for x in v]
        if not values:
            raise CaseError("vary", k, f"value {v!r}: give a non-empty list of values")
        coords[str(k)] = values
    return Plan(list(coords), coords, bool(zipped))


# ------------------------------------------------------------------ one member (on a worker)
def _read_summary(folder: Path) -> dict | None:
    try:
        return json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return None


def _host_slots(client) -> dict[str, int]:
    """Task threads per host among the workers ``client``'s scheduler knows now
    (``{"10.0.0.7": 2}``)."""
    try:
        workers = client.scheduler_info(n_workers=-1)["workers"]
    except TypeError:   # distributed before 2025: every worker by default
        workers = client.scheduler_info()["workers"]
    slots: dict[str, int] = {}
    for addr, w in workers.items():
        host = addr.rsplit(":", 1)[0]
        slots[host] = slots.get(host, 0) + int(w["nthreads"])
    return slots


def _worker_threads(planned: Mapping[str, int] | None = None) -> int:
    """Numba threads for a member on this worker: the cores this process may use shared by
    the task threads of every worker on its host, so that members x threads = cores there
    (``dask worker --nworkers 2 --nthreads 1`` on a 16-core node: 8 each).

    ``planned`` is the per-host count the sweep saw when it submitted its members. The larger
    of it and today's count is used, so that a member rerun while a lost worker's nanny is
    still restarting it does not take that worker's cores as well."""
    cores = usable_cores()
    try:
        from distributed import get_client, get_worker
        me = get_worker()
        host = me.address.rsplit(":", 1)[0]
        slots = max(_host_slots(get_client()).get(host, 0), (planned or {}).get(host, 0))
        slots = slots or me.state.nthreads
    except Exception:  # noqa: BLE001 - not on a worker, or no scheduler to ask: one slot
        slots = 1
    return max(1, cores // max(1, slots))


def run_member(case: str, overrides: dict, folder: str, threads: int | None = None,
               planned: Mapping[str, int] | None = None) -> dict:
    """Run one member (the Dask task; it never raises): ``case`` (a path) with ``overrides``
    (dotted keys) in ``folder`` on ``threads`` numba threads (None: this worker's share of
    its host's cores, ``planned`` being the task threads per host when the sweep began).
    A completed member is reused; a member with a checkpoint and no final status (its worker
    was lost, or it was interrupted) is resumed. Returns ``{"status", "error", "how",
    "wall_s"}``, ``how`` one of ``"ran"``, ``"resumed"``, ``"reused"``; ``wall_s`` leaves
    out any wait for the lock.

    One process at a time runs a member: another one started on it (Dask rerunning a task
    it thinks lost while the first still runs, or the same sweep started twice) waits on the
    lock file beside its folder, then reuses or resumes what the first left.
    """
    out = Path(folder)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        lock = FolderLock(out.with_name(out.name + LOCK_SUFFIX))
        lock.acquire()
    except OSError as e:
        return {"status": "failed", "error": f"cannot lock {out}: {e}", "how": "ran",
                "wall_s": 0.0}
    try:
        return _run_member_locked(case, overrides, out, threads, planned)
    finally:
        lock.release()


def _run_member_locked(case, overrides, out: Path, threads, planned) -> dict:
    from . import checkpoint, rundir
    from .api import resume, run
    from .errors import PluginError, PluginFailed, RunAborted, RunInterrupted

    t0 = time.perf_counter()
    done = _read_summary(out)
    if done is not None and done.get("status") == "completed":
        return {"status": "completed", "error": "", "how": "reused", "wall_s": 0.0}
    n = threads or _worker_threads(planned)
    unfinished = done is None or done.get("status") == "interrupted"
    how = "resumed" if unfinished and rundir.is_run(out) and checkpoint.listing(out) else "ran"
    try:
        if how == "resumed":
            res = resume(out, threads=n)
        else:
            res = run(case, overwrite=True, **{k.replace(".", "__"): v for k, v in {
                **overrides, "output.dir": str(out), "run.threads": n,
                "output.progress": False}.items()})
        status, error = res.summary["status"], res.summary.get("cause") or ""
    except (CaseError, PluginError) as e:
        status, error = INVALID, str(e)
    except RunAborted as e:
        status, error = "aborted", str(e)
    except RunInterrupted as e:
        status, error = "interrupted", str(e)
    except PluginFailed as e:
        status, error = "failed", str(e)
    except Exception as e:  # noqa: BLE001 - a member's failure must not stop the sweep
        status, error = "failed", f"{type(e).__name__}: {e}"
    return {"status": status, "error": error, "how": how, "wall_s": time.perf_counter() - t0}


# ------------------------------------------------------------------ gathering
#: summary.json numbers per metre of depth in 2-D (a 2-D particle's mass is per metre):
#: their unit, to which " m-1" is added where the member's ``dim`` is 2
PER_DEPTH = {"fluid_mass": "kg", "energy.E0_J": "J"}

#: the long names of summary.json's own numbers (docs/user-guide.md, "summary.json")
SUMMARY_NAMES = {
    "particles": "number of particles (fluid, walls and dummies)",
    "fluid_particles": "number of fluid particles",
    "dim": "spatial dimension",
    "dx_m": "particle spacing",
    "dt_s": "the last time step",
    "dt_min_s": "the smallest time step",
    "dt_max_s": "the largest time step",
    "steps": "time steps made",
    "t_end_s": "simulated time reached",
    "failed_at_s": "time of the step that went bad (an aborted run)",
    "frames": "frames written",
    "sessions": "sessions of the run (1, and 1 more for each resume)",
    "setup_s": "wall-clock time of the set-up",
    "first_step_s": "wall-clock time of the first step (includes loading compiled code)",
    "stepping_s": "wall-clock time of the time loop",
    "wall_s": "wall-clock time of the run",
    "particle_steps_per_s": "throughput after the first step: particles x steps per second "
                            "of wall-clock time",
    "threads": "numba threads used",
    "neighbour_builds": "rebuilds of the neighbour table",
    "fluid_outside_walls": "fluid particles beyond a wall at the end",
    "wall_corrections": "fluid particles put back by the wall safeguard, in total",
    "vmax_m_s": "largest fluid speed at the end",
    "fluid_mass": "total fluid mass (per metre of depth in 2-D)",
    "energy.E0_J": "initial kinetic + potential energy of the fluid (per metre of depth in "
                   "2-D; potential from the origin)",
    "energy.max_E_over_E0": "largest fluid energy over its initial value, at the frames",
    "checkpoints.written": "checkpoints written",
    "checkpoints.last_bytes": "size of the last checkpoint",
    "checkpoints.write_s": "wall-clock time spent writing checkpoints",
}

#: an integer variable's value where a member has none (it failed before reporting), declared
#: as the variable's ``_FillValue``: netCDF's default for a 32-bit integer (NC_FILL_INT), in
#: the int64 variables; xarray fills the NaNs as floats before casting, and this one a float
#: holds exactly (the 64-bit default, -2**63 + 2, would be written as -2**63)
INT_FILL = -2147483647


def _units(name: str, dim=2) -> str | None:
    """The CF units of the summary.json number ``name`` (dotted) of a ``dim``-D member: by
    the name's suffix (:func:`sphframe.gauges.name_units`: "1" for a count or a ratio), the
    masses and energies per metre of depth in 2-D."""
    from .gauges import name_units

    if name in PER_DEPTH:
        return PER_DEPTH[name] + (" m-1" if dim == 2 else "")
    return name_units(name)


def _long_name(name: str) -> str:
    if name in SUMMARY_NAMES:
        return SUMMARY_NAMES[name]
    parts = name.split(".")
    if parts[0] == "solver" and len(parts) >= 3 and parts[-1] in ("mean", "max"):
        what = "mean" if parts[-1] == "mean" else "largest value"
        return f"{what} over the steps of the solver's {'.'.join(parts[1:-1])}"
    if parts[0] == "boundaries" and len(parts) >= 3:
        return f"boundary {parts[1]}: {'.'.join(parts[2:])} (its diagnostics)"
    return f"summary.json: {name}"


def _numbers(summary: dict, prefix: str = "") -> dict:
    """The numeric scalars of a summary, nested keys dotted (``energy.max_E_over_E0``):
    integers (and true/false, as 1/0) as ints, the others as floats."""
    out = {}
    for k, v in summary.items():
        if isinstance(v, dict):
            out.update(_numbers(v, f"{prefix}{k}."))
        elif isinstance(v, (bool, int)):
            out[prefix + k] = int(v)
        elif isinstance(v, float):
            out[prefix + k] = float(v)
    return out


def _coord_value(v):
    """A value as a netCDF coordinate can hold it: numbers and strings as they are, anything
    else (true, lists, tables) as its TOML text."""
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        return _text(v)
    return v


def _member_dataset(root: Path, pl: Plan, m: Member, record: dict):
    import numpy as np
    import xarray as xr

    from .gauges import cf_attrs

    folder = root / MEMBERS / m.folder
    ds = xr.Dataset()
    gauges = folder / "gauges.nc"
    if record["status"] != INVALID and gauges.is_file():
        try:
            ds = xr.load_dataset(gauges)
            ds.attrs = {}
        except (OSError, ValueError):
            pass
    summary = _read_summary(folder) if record["status"] != INVALID else None
    for name, value in _numbers(summary or {}).items():
        if name not in ds:
            attrs = {"long_name": _long_name(name)}
            unit = _units(name, (summary or {}).get("dim", 2))
            if unit:
                attrs["units"] = unit
            ds[name] = ((), np.int64(value) if isinstance(value, int) else value,
                        cf_attrs(name, attrs, "summary.json"))
    ds["status"] = ((), record["status"], {"long_name": "the member's end: completed, "
                                           "aborted, failed, interrupted, invalid or lost"})
    ds["error"] = ((), record["error"] or "", {"long_name": "why the member did not "
                                               "complete (empty if it did)"})
    ds["folder"] = ((), str(Path(MEMBERS) / m.folder),
                    {"long_name": "the member's run folder, relative to the sweep's"})
    ds["member_wall_s"] = ((), float(record.get("wall_s", np.nan)),
                           {"units": "s", "long_name": "wall time of the member's task in "
                                                       "this sweep (0 if reused)"})
    first = pl.dims[0]
    ds = ds.expand_dims({d: [_coord_value(m.values[d])] for d in pl.dims})
    if pl.zipped:
        ds = ds.assign_coords({k: (first, [_coord_value(m.values[k])]) for k in pl.keys[1:]})
    return ds


def _assemble_dataset(root: Path, pl: Plan, records: dict, attrs: dict):
    import xarray as xr

    from .gauges import cf_attrs

    parts = [_member_dataset(root, pl, m, records[m.folder]) for m in pl.members]

    def merge(pieces):
        return xr.merge(pieces, join="outer", compat="no_conflicts",
                        combine_attrs="drop_conflicts")

    try:
        ds = merge(parts)
    except xr.MergeError:
        # a varied key moved a gauge: its coordinates (probe_x ...) differ between members,
        # so they are put on the sweep's dimensions too
        moved = []
        for part in parts:
            names = [c for c in part.coords if c not in part.dims and c not in pl.keys]
            part = part.reset_coords(names)
            moved.append(part.assign({n: part[n].expand_dims({d: part[d].values
                                                              for d in pl.dims})
                                      for n in names}).set_coords(names))
        ds = merge(moved)
    for d in pl.dims:   # the values in the order given, not sorted
        ds = ds.reindex({d: [_coord_value(v) for v in pl.coords[d]]})
    for k in pl.keys:   # units by the key's suffix: particles.dx_m "m", rheology.n "1"
        if k not in pl.dims and all(isinstance(x, int) and not isinstance(x, bool)
                                    for x in pl.coords[k]):
            ds = ds.assign_coords({k: ds[k].astype("int64")})   # the zip's join made floats
        v = ds.variables[k]
        v.attrs = cf_attrs(k, {**v.attrs, "long_name": f"case key {k}"}, "case key",
                           v.dtype.kind in "iufb")
    _integers(ds, parts)
    _complete_attrs(ds)
    ds.attrs.update(attrs)
    return ds


def _integers(ds, parts) -> None:
    """The summary's integers (counts) back as integers, which the outer join of the members
    made floats: int64 where every member has a value; else kept as floats with NaN for the
    missing ones in memory (as ``xarray.open_dataset`` reads them back), written as int64 with
    :data:`INT_FILL` as their ``_FillValue``."""
    import numpy as np

    kinds = {}
    for part in parts:
        for name, v in part.data_vars.items():
            kinds.setdefault(name, set()).add(v.dtype.kind)
    for name, seen in kinds.items():
        if not seen <= set("iub") or name not in ds.data_vars:
            continue
        v = ds.variables[name]
        if v.dtype.kind == "f" and np.isnan(v.values).any():
            v.encoding.update({"dtype": "int64", "_FillValue": INT_FILL})
        else:
            ds[name] = v.astype("int64")
            ds.variables[name].encoding.pop("_FillValue", None)


def _complete_attrs(ds) -> None:
    """Every variable and coordinate with a ``long_name`` and, if it is a number, ``units``
    (what the members' attributes left out, or lost where they differed between members)."""
    from .gauges import cf_attrs

    dims = ds["dim"].values if "dim" in ds.data_vars else None
    for name, v in ds.variables.items():
        numeric = v.dtype.kind in "iufb"
        if numeric and "units" not in v.attrs and name in PER_DEPTH and dims is not None:
            present = {int(d) for d in dims.ravel() if d == d and d != INT_FILL}
            if len(present) == 1:
                v.attrs["units"] = _units(name, present.pop())
            else:   # 2-D and 3-D members: per metre of depth in the 2-D ones only
                v.attrs.setdefault("comment", f"units: {PER_DEPTH[name]} m-1 for the 2-D "
                                              f"members, {PER_DEPTH[name]} for the 3-D ones")
                continue
        v.attrs.update(cf_attrs(name, v.attrs, "sweep", numeric))


def gather(out):
    """The records of the sweep in ``out`` as one Dataset (what ``sweep.nc`` holds), from its
    plan and every member's folder. Members that never ran are ``lost``."""
    root = Path(out)
    try:
        meta = json.loads((root / PLAN).read_text())
    except (OSError, ValueError):
        raise CaseError(str(root), None, f"is not a sweep folder (no readable {PLAN})") from None
    pl = plan(meta["plan"]["values"], meta["plan"]["zipped"])
    records = {}
    for m in pl.members:
        rec = meta.get("records", {}).get(m.folder)
        if rec is None:
            s = _read_summary(root / MEMBERS / m.folder)
            rec = ({"status": s.get("status", LOST), "error": s.get("cause") or ""} if s
                   else {"status": LOST, "error": "the member never reported"})
        records[m.folder] = rec
    return _assemble_dataset(root, pl, records, _attrs(meta))


def _attrs(meta: dict) -> dict:
    from . import __version__
    return {"title": "sphframe sweep", "sphframe_version": __version__,
            "case": meta["case"], "varied_keys": json.dumps(meta["plan"]["keys"]),
            "zipped": int(meta["plan"]["zipped"]), "overrides": json.dumps(meta["overrides"]),
            "plan": json.dumps(meta["plan"])}


def _write(ds, path: Path) -> None:
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp)


# ------------------------------------------------------------------ the sweep
def _check_members(case_path: str, overrides: dict, pl: Plan, root: Path) -> dict:
    """Validate every member's case here, before anything runs: {folder: error} of the
    invalid ones. Every member invalid is the sweep's error (a misspelt key, a bad base
    override): raised as the first member's :class:`CaseError`."""
    from .api import load_case
    from .errors import PluginError

    bad, first = {}, None
    for m in pl.members:
        try:
            load_case(case_path, {**overrides, **m.values,
                                  "output.dir": str(root / MEMBERS / m.folder)})
        except (CaseError, PluginError) as e:
            bad[m.folder] = str(e)
            first = first or e
    if len(bad) == len(pl.members):
        raise first
    return bad


def _claim(root: Path, meta: dict, overwrite: bool) -> None:
    """Make ``root`` the sweep's folder: new, the same sweep again (its completed members
    are reused, the unfinished ones resumed) or, with ``overwrite``, cleared first."""

    if root.exists() and not root.is_dir():
        raise CaseError(str(root), None, "is a file, not a folder: choose another --out")
    if root.is_dir() and any(root.iterdir()):
        try:
            old = json.loads((root / PLAN).read_text())
        except (OSError, ValueError):
            raise CaseError(str(root), None, "the folder is not empty and holds no sweep "
                                             f"(no {PLAN}): choose another --out; sphframe "
                                             "will not clear it") from None
        same = all(old.get(k) == meta[k] for k in ("case", "plan", "overrides"))
        if not same and not overwrite:
            raise CaseError(str(root), None, "holds another sweep (another case, other varied "
                                             "values or other --set): use --overwrite to "
                                             "replace it, or another --out")
        if overwrite:
            clear(root)
    try:
        write_json(root / PLAN, meta)
    except OSError as e:
        raise CaseError(str(root), None, f"cannot write there: {e.strerror or e}") from None


class _Progress:
    """One line on stderr each time a member ends: done, running, waiting and failed."""

    def __init__(self, total: int, show: bool):
        self.total, self.show = total, show
        self.done = self.failed = 0

    def report(self, name: str, rec: dict, running: int) -> None:
        self.done += 1
        self.failed += rec["status"] != "completed"
        if not self.show:
            return
        waiting = self.total - self.done - running
        if rec["how"] == "reused":
            end = "completed earlier, reused"
        else:
            end = (("resumed, " if rec["how"] == "resumed" else "") + rec["status"]
                   + (f": {rec['error']}" if rec["error"] else "")
                   + (f" in {rec['wall_s']:.1f} s" if rec["status"] != INVALID else ""))
        print(f"sweep: {self.done}/{self.total} done ({self.failed} failed), {running} "
              f"running, {waiting} waiting | {name}: {end}", file=sys.stderr, flush=True)


def _dotted(keys: Mapping[str, Any] | None, what: str) -> tuple[dict, dict]:
    """Dotted keys and the keys their shortcuts imply (:func:`sphframe.api.expand_shortcuts`);
    the sweep owns the members' folders and thread counts."""
    from .api import expand_shortcuts

    out, implied = expand_shortcuts(keys)
    for key in ("output.dir", "run.threads"):
        if key in out:
            raise CaseError(what, key, "is set by the sweep for each member (use --out for "
                                       "the sweep's folder and --threads for its threads)")
    return out, implied


def _local_cluster(n_workers: int):
    import logging

    from distributed import Client, LocalCluster

    # ":0": the scheduler's HTTP port wherever one is free (two sweeps at once)
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR)
    return cluster, Client(cluster)


def _connect(scheduler):
    from distributed import Client

    if isinstance(scheduler, Client):
        return scheduler
    try:
        return Client(scheduler, timeout="20s")
    except (OSError, TimeoutError, ValueError) as e:
        raise CaseError("--scheduler", None, f"value {str(scheduler)!r}: cannot reach a Dask "
                                             f"scheduler there ({e})") from None


def _inputs(case, vary, zipped, overrides, out):
    """The sweep's case file, its --set keys (dotted), its plan and its folder, checked."""
    from .api import find_case
    from .plugins import Plugins

    base, implied = _dotted(overrides, "--set")
    if isinstance(vary, Mapping):
        vary, more = _dotted(vary, "--vary")
        implied = {k: v for k, v in {**implied, **more}.items() if k not in vary}
    base = {**implied, **base}
    pl = plan(vary, zipped)
    both = sorted(set(base) & set(pl.keys))
    if both:
        raise CaseError("--set", both[0], "is varied too: give it with --vary or --set, not "
                                          "both")
    if isinstance(case, Mapping):
        raise CaseError("<dict>", None, "a sweep runs a case file or a bundled case by name: "
                                        "save the dict as TOML first")
    case_path = str(Path(find_case(case, Plugins())).resolve())
    root = Path(out if out is not None else Path("results") / f"sweep_{Path(case_path).stem}")
    return case_path, base, pl, root.resolve()


def check(case, vary: Mapping[str, Sequence], *, zipped: bool = False, out=None,
          overrides: Mapping[str, Any] | None = None) -> tuple[Plan, dict, Path]:
    """Validate a sweep without running or writing anything: ``(plan, invalid, folder)``,
    ``invalid`` the members' error messages by folder name. Raises :class:`CaseError` as
    :func:`sweep` does (every member invalid, a bad ``vary``)."""
    case_path, base, pl, root = _inputs(case, vary, zipped, overrides, out)
    return pl, _check_members(case_path, base, pl, root), root


def sweep(case, vary: Mapping[str, Sequence], *, zipped: bool = False, out=None,
          scheduler=None, workers: int | None = None, threads: int | None = None,
          overrides: Mapping[str, Any] | None = None, overwrite: bool = False,
          progress: bool = True):
    """Run ``case`` (a TOML path or a bundled case name) once per member of ``vary`` (dotted
    key -> list of values: their Cartesian product, or their zip with ``zipped``) and return
    the gathered records, the Dataset written to ``OUT/sweep.nc`` (``out``; default
    ``results/sweep_<case>``).

    ``overrides`` are dotted keys set in every member. ``scheduler`` is the address of a
    running ``dask.distributed`` scheduler (``"tcp://host:8786"``) or a ``Client``; by
    default a local cluster of ``workers`` processes (default: one per core, at most one per
    member) runs the members, each on ``threads`` numba threads (default: the cores shared
    out, so that workers x threads = cores; on a given scheduler, the cores of each worker's
    host shared by the task threads of the workers there). ``overwrite`` replaces another sweep in ``out``; the same sweep
    again reuses its completed members and resumes the unfinished ones. Raises
    :class:`CaseError` for bad input (every member invalid, a bad ``vary``, an unusable
    ``out``); a member's failure is recorded in the Dataset (``status``, ``error``).
    """
    t0 = time.perf_counter()
    for flag, n in (("--workers", workers), ("--threads", threads)):
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
            raise CaseError(flag, None, f"value {n!r}: give a whole number >= 1")
    case_path, base, pl, root = _inputs(case, vary, zipped, overrides, out)
    bad = _check_members(case_path, base, pl, root)
    meta = {"written_by": "sphframe sweep", "case": case_path, "plan": pl.as_dict(),
            "overrides": base}
    _claim(root, meta, overwrite)
    records = {f: {"status": INVALID, "error": e, "how": "ran", "wall_s": 0.0}
               for f, e in bad.items()}
    todo = [m for m in pl.members if m.folder not in bad]
    cluster = own = None
    if scheduler is None:
        cores = usable_cores()
        n_workers = workers or max(1, min(len(todo), cores // (threads or 1)))
        per = threads or max(1, cores // n_workers)
        cluster, client = _local_cluster(n_workers)
    else:
        client, per = _connect(scheduler), threads
        own = client if client is not scheduler else None   # an address: our client
    shown = _Progress(len(pl.members), progress)
    for f in bad:
        shown.report(f, records[f], 0)
    from distributed import as_completed

    token = f"{os.getpid()}-{time.time_ns()}"
    planned = _host_slots(client) if per is None else None
    try:
        futures = {}
        for m in todo:
            (root / MEMBERS).mkdir(parents=True, exist_ok=True)
            fut = client.submit(run_member, case_path, {**base, **m.values},
                                str(root / MEMBERS / m.folder), per, planned,
                                key=f"sphframe-{m.folder}-{token}", pure=False)
            futures[fut] = m
        mine = {f.key for f in futures}
        for fut in as_completed(list(futures)):
            m = futures[fut]
            try:
                rec = fut.result()
            except Exception as e:  # noqa: BLE001 - its worker lost too often, cancelled ...
                rec = {"status": LOST, "error": f"{type(e).__name__}: {e}", "how": "ran",
                       "wall_s": math.nan}
            records[m.folder] = rec
            meta["records"] = records
            write_json(root / PLAN, meta)
            try:
                # tasks assigned to a worker, at most one running per task thread
                assigned = sum(k in mine for ks in client.processing().values() for k in ks)
                running = min(assigned, sum(client.nthreads().values()))
            except Exception:  # noqa: BLE001 - only for the progress line
                running = 0
            shown.report(m.folder, rec, running)
    finally:
        if cluster is not None:
            client.close()
            cluster.close()
        elif own is not None:
            own.close()
    wall = time.perf_counter() - t0
    members_wall = sum(r.get("wall_s", 0.0) for r in records.values()
                       if math.isfinite(r.get("wall_s", math.nan)))
    meta["records"] = records
    meta["wall_s"], meta["members_wall_s"] = wall, members_wall
    write_json(root / PLAN, meta)
    ds = _assemble_dataset(root, pl, records, {**_attrs(meta), "sweep_wall_s": wall,
                                       "members_wall_s": members_wall})
    _write(ds, root / GATHERED)
    if progress:
        print(f"sweep: {len(pl.members)} members, {shown.failed} failed, in {wall:.1f} s "
              f"(the members' wall times add up to {members_wall:.1f} s) -> "
              f"{root / GATHERED}", file=sys.stderr)
    return ds
