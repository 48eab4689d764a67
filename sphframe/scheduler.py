"""The scheduler: builds the step pipeline from a resolved case and runs the time loop.

One time step reads like the paper's algorithm: the case's ``scheme.steps`` operators are applied
in order, ``particles = op(particles, nbrs, dt)``. The scheduler owns the time loop, the neighbour
table, health checks, roll-back, checkpoints and the hooks around every step; the run's record
(frames, run.log, summary.json) is the :class:`~sphframe.recorder.Recorder`'s, and everything
that carries from one step to the next is the :class:`~sphframe.state.RunState`. It knows no
physics law.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
import traceback
from contextlib import contextmanager
from pathlib import Path

import numba
import numpy as np
from numba import njit

from . import checkpoint, geometry, warmup
from .case import periodic_bounds, periods, to_toml
from .errors import (CaseError, PluginError, PluginFailed, RunAborted, RunInterrupted,
                     RunStoppedAtOnce, StepFailed)
from .fileio import write_text
from .gauges import FILE, GaugeRecord
from .interfaces import BoundarySet, Context
from .kernels import Kernel
from .neighbours import NeighbourList
from .particles import CORE_FIELDS, concatenate
from .recorder import Recorder
from .state import RunState, Snapshot, StateMismatch
from .sizing import BYTES_PER_PARTICLE, memory_limit_bytes
from .threads import threads_for

__all__ = ["Simulation", "BYTES_PER_PARTICLE"]


@njit(cache=True)
def _health(pos, vel, vel_n, rho, n_fluid, lo, hi, dt):
    """(bad count, outside count, max |v|, min rho, max rho, max |v - v_n| / dt) over the
    fluid block."""
    dim = pos.shape[1]
    bad = 0
    outside = 0
    vmax = 0.0
    amax = 0.0
    rmin = np.inf
    rmax = -np.inf
    for i in range(n_fluid):
        v2 = 0.0
        a2 = 0.0
        out = 0
        for k in range(dim):
            v2 += vel[i, k] * vel[i, k]
            dv = vel[i, k] - vel_n[i, k]
            a2 += dv * dv
            if not (pos[i, k] >= lo[k] and pos[i, k] <= hi[k]):
                out = 1
        if not (v2 < math.inf) or not (abs(rho[i]) < math.inf):   # NaN or infinite
            bad += 1
        outside += out
        vmax = max(vmax, v2)
        amax = max(amax, a2)
        rmin = min(rmin, rho[i])
        rmax = max(rmax, rho[i])
    return bad, outside, math.sqrt(vmax), rmin, rmax, math.sqrt(amax) / dt


@njit(cache=True)
def _mechanical_energy(pos, vel, mass, g, n_fluid):
    """sum over the fluid of m (|v|^2 / 2 - g . r) [J (per metre in 2-D)]."""
    e = 0.0
    for i in range(n_fluid):
        s = 0.0
        for k in range(pos.shape[1]):
            s += 0.5 * vel[i, k] * vel[i, k] - g[k] * pos[i, k]
        e += mass[i] * s
    return e


class Simulation:
    """A prepared run: the particles and their :class:`RunState`, the neighbour table, the
    step pipeline, boundaries and writers. :meth:`run` is the time loop."""

    def __init__(self, case: dict, plugins, source: str, out_dir: Path | None = None):
        t0 = time.perf_counter()
        warmup.assist()  # on a cold numba cache a second core compiles from the other end
        self.case, self.plugins, self.source = case, plugins, source
        self.out_dir = Path(out_dir or case["output"]["dir"])
        self._where = "set-up"
        pc, fl = case["particles"], case["fluid"]
        dim, dx = pc["dim"], pc["dx_m"]
        if len(case["physics"]["gravity_m_s2"]) != dim:
            raise CaseError(source, "physics.gravity_m_s2", f"needs {dim} entries")
        kernel = Kernel(pc["kernel"], dim, pc["h_over_dx"] * dx)
        self.ctx = Context(dim=dim, dx_m=dx, h_m=kernel.h, kernel=kernel,
                           rho0_kg_m3=fl["rho0_kg_m3"],
                           gravity_m_s2=np.asarray(case["physics"]["gravity_m_s2"], float),
                           case=case, source=source, plugins=plugins,
                           period_m=np.asarray(periods(case)),
                           steps=tuple(case["scheme"]["steps"]))
        if "rheology" in case:
            law_name = case["rheology"]["law"]
            law = plugins.rheology.get(law_name)
            params = {k: v for k, v in case["rheology"].items() if k != "law"}
            self.ctx.rheology = self._load(f"rheology law '{law_name}'", law, params=params)
        bounds = [self._load(f"boundary '{name}'", plugins.boundaries.get(p["type"]),
                             params=_untyped(p), ctx=self.ctx, name=name)
                  for name, p in case["boundaries"].items()]
        self.ctx.boundaries = self.boundaries = BoundarySet(bounds)
        self._hook("sphframe_configure", case=case)

        self._check_size(bounds)
        self._check_fluid_inside()
        blocks = [geometry.fluid_block(b["lo_m"], b["hi_m"], dx, fl["rho0_kg_m3"],
                                       self.ctx.gravity_m_s2, fl["initial_pressure"] == "hydrostatic")
                  for b in fl["blocks"]]
        owned = []
        for b in bounds:
            bb = self._load(f"boundary '{b.name}' (blocks)", b.blocks)
            owned.append(bb)
            blocks.extend(bb)
        p = concatenate(dim, blocks)
        for b, bb in zip(bounds, owned):
            self._load(f"boundary '{b.name}' (setup)", b.setup, p, [blk["_start"] for blk in bb])
        if fl["initial_pressure"] == "hydrostatic":
            geometry.extend_hydrostatic(p, fl["rho0_kg_m3"], self.ctx.gravity_m_s2)
        self.state = RunState(particles=p, dt_s=case["time"]["dt_s"],
                              dt_limit=case["time"]["step"])

        self.ops = self._build_pipeline()
        self.skin = pc["skin_over_dx"] * dx
        lo, hi = self._domain()
        self.domain = (lo, hi)
        # an open side (inf) is not a bound for the cell grid: it spans the particles at start
        margin = case["run"]["domain_margin_m"]
        grid_lo = np.where(np.isfinite(lo), lo, p.position.min(axis=0) - margin)
        grid_hi = np.where(np.isfinite(hi), hi, p.position.max(axis=0) + margin)
        for k, bounds in enumerate(periodic_bounds(case)):
            if bounds:   # the grid is the period; particles wrap, never escape
                grid_lo[k], grid_hi[k] = bounds
                self.domain[0][k], self.domain[1][k] = -np.inf, np.inf
        self.nbrs = NeighbourList(dim, p.n, kernel.support + self.skin, grid_lo, grid_hi,
                                  kernel=kernel, period=self.ctx.period_m)
        self._perm = np.empty(p.n_fluid, dtype=np.int64)
        self._g = float(np.linalg.norm(self.ctx.gravity_m_s2))
        self._boundary_speed = self.boundaries.max_speed()   # a wavemaker's top speed
        self._scratch = {}
        self.writers = []
        for w in case["output"]["writers"]:
            table = case["writers"][w]
            writer = self._load(f"writer '{w}'", plugins.writers.get(table["type"]),
                                params=_untyped(table), ctx=self.ctx, out_dir=self.out_dir)
            writer.name = w
            self._load(f"writer '{w}' (setup)", writer.setup, p)
            self.writers.append(writer)
        self.gauges = []
        for g, table in case["gauges"].items():
            gauge = self._load(f"gauge '{g}'", plugins.gauges.get(table["type"]),
                               params=_untyped(table), ctx=self.ctx, name=g)
            self._load(f"gauge '{g}' (setup)", gauge.setup, p)
            self.gauges.append(gauge)
        self._gauge_record = None
        self.state.neighbours = self.nbrs
        self.state.plugins = self.stateful()
        self._snapshot = Snapshot(self.state)
        self._land = None
        self.setup_s = time.perf_counter() - t0

    # the state, under the names plugins and scripts have always used
    particles = property(lambda self: self.state.particles,
                         doc="The particle set (:class:`sphframe.Particles`).")
    t = property(lambda self: self.state.t_s, lambda self, v: setattr(self.state, "t_s", v),
                 doc="Simulated time [s].")
    step = property(lambda self: self.state.step, lambda self, v: setattr(self.state, "step", v),
                    doc="Steps completed.")
    stats = property(lambda self: self.state.stats, doc="Health numbers of the last step.")
    dt_limit = property(lambda self: self.state.dt_limit, doc="What set the last step.")
    corrected = property(lambda self: self.state.corrected,
                         doc="Fluid particles put back by the boundaries so far.")

    @property
    def dt(self) -> float:
        """The last step (or the first one to take) [s]."""
        return self.state.dt_s

    @dt.setter
    def dt(self, value: float) -> None:
        self.state.dt_s = value

    # ------------------------------------------------------------------ plugins
    def _load(self, where: str, fn, *args, **kwargs):
        """Call a plugin at set-up; an unexpected exception names it (:class:`PluginFailed`)."""
        try:
            return fn(*args, **kwargs)
        except (CaseError, PluginError, PluginFailed):
            raise
        except Exception as e:
            raise PluginFailed(where, _describe(e)) from e

    def _hook(self, name: str, **kwargs):
        """Call hook ``name``; an exception names the plugin whose implementation raised it."""
        try:
            return getattr(self.plugins.hook, name)(**kwargs)
        except (CaseError, PluginError, PluginFailed, StepFailed):
            raise
        except Exception as e:
            raise PluginFailed(f"hook {name} of plugin '{self._culprit(name, e)}'",
                               _describe(e)) from e

    def _culprit(self, hook: str, exc: BaseException) -> str:
        codes = {impl.function.__code__: impl.plugin_name
                 for impl in getattr(self.plugins.hook, hook).get_hookimpls()}
        for frame, _ in traceback.walk_tb(exc.__traceback__):
            if frame.f_code in codes:
                return codes[frame.f_code]
        return "?"

    def _blame(self, exc: BaseException) -> str:
        """Where an exception in the time loop came from: the step (or boundary, writer)
        being run, and the innermost plugin object whose method raised it if that is
        another one (a rheology law called by the viscosity step)."""
        names = {id(op): f"step '{op.name}'" for op in self.ops}
        names.update({id(b): f"boundary '{b.name}'" for b in self.boundaries.items})
        names.update({id(w): f"writer '{w.name}'" for w in self.writers})
        if self.ctx.rheology is not None:
            names[id(self.ctx.rheology)] = f"rheology law '{self.case['rheology']['law']}'"
        inner = None
        for frame, _ in traceback.walk_tb(exc.__traceback__):
            me = frame.f_locals.get("self")
            if me is not None and id(me) in names:
                inner = names[id(me)]
        if inner is None or self._where.startswith(inner):
            return self._where
        return f"{inner} (in {self._where})"

    def stateful(self) -> dict:
        """Every plugin whose state a checkpoint saves, by key (``steps.<name>``,
        ``boundaries.<name>``, ``writers.<name>``)."""
        out = {f"steps.{op.name}": op for op in self.ops}
        out.update({f"boundaries.{b.name}": b for b in self.boundaries.items})
        out.update({f"writers.{w.name}": w for w in self.writers})
        return out

    # ------------------------------------------------------------------ set-up helpers
    def _check_size(self, bounds):
        dx = self.ctx.dx_m
        n = sum(geometry.block_count(b["lo_m"], b["hi_m"], dx) for b in self.case["fluid"]["blocks"])
        n += sum(b.count() for b in bounds)
        limit = memory_limit_bytes(self.case)
        need = n * BYTES_PER_PARTICLE
        if need > limit:
            raise CaseError(self.source, "particles.dx_m",
                            f"value {dx!r} gives {n:,} particles needing about {need / 2**30:.1f} GiB;"
                            f" this machine allows {limit / 2**30:.1f} GiB: use a larger dx_m")

    def _check_fluid_inside(self):
        box = self.boundaries.interior()
        if box is None:
            return
        lo, hi = box
        tol = 1e-9
        for n, b in enumerate(self.case["fluid"]["blocks"]):
            for key, corner in (("lo_m", b["lo_m"]), ("hi_m", b["hi_m"])):
                c = np.asarray(corner)
                if np.any(c < lo - tol) or np.any(c > hi + tol):
                    raise CaseError(self.source, f"fluid.blocks[{n}].{key}",
                                    f"value {corner} lies outside the boundaries' interior "
                                    f"{lo.tolist()} .. {hi.tolist()}: the water must be inside the tank")

    def _domain(self):
        p = self.particles
        margin = self.case["run"]["domain_margin_m"]
        box = self.boundaries.domain()
        if box is None:
            box = (p.position.min(axis=0), p.position.max(axis=0))
        lo = np.minimum(box[0], p.position.min(axis=0)) - margin
        hi = np.maximum(box[1], p.position.max(axis=0)) + margin
        return lo.astype(np.float64), hi.astype(np.float64)

    def _build_pipeline(self):
        """Instantiate the operators; fail before step 1 if a field is read before it is written."""
        p = self.particles
        available = set(CORE_FIELDS) | set(p.fields)
        ops = []
        written_by = {}
        for name in self.case["scheme"]["steps"]:
            cls = self.plugins.operators.get(name)
            for f, comp in cls.declares.items():
                p.declare(f, comp)
            written_by.update({f: name for f in cls.writes})
        for name in self.case["scheme"]["steps"]:
            cls = self.plugins.operators.get(name)
            for f in cls.reads:
                if f not in available:
                    hint = (f"; it is written by '{written_by[f]}', which must come earlier"
                            if f in written_by else "; no step in scheme.steps writes it")
                    raise CaseError(self.source, "scheme.steps",
                                    f"step '{name}' reads field '{f}' before any step writes it{hint}")
            available |= set(cls.writes)
            params = {**self.case["steps"][name],
                      **{k: self.case["scheme"][k] for k in cls.shared_params}}
            op = self._load(f"step '{name}'", cls, params=params, ctx=self.ctx)
            op.name = name
            op.moves = "position" in cls.writes  # its pair geometry must then be recomputed
            op.changes_density = "density" in cls.writes  # quantities derived from it too
            op.label = f"step '{name}'"     # for messages; made once, not every step
            ops.append(op)
        for op in ops:
            self._load(f"step '{op.name}' (setup)", op.setup, p)
        return ops

    # ------------------------------------------------------------------ the time loop
    def step_text(self) -> str:
        """'dt = 0.0005 s (fixed)' or 'adaptive dt <= 0.01 s', for messages."""
        tc = self.case["time"]
        return (f"dt = {tc['dt_s']:g} s (fixed)" if tc["step"] == "fixed"
                else f"adaptive dt <= {tc['dt_max_s']:g} s")

    def next_dt(self, t_stop: float) -> float:
        """The step to take now: fixed, or the adaptive limits (``time`` keys), shortened so
        that the step lands on ``t_stop`` (the next frame or the end) without leaving a sliver.
        Sets ``state.dt_limit`` to the name of the limit that decided."""
        tc, st = self.case["time"], self.state
        left = t_stop - st.t_s
        if tc["step"] == "fixed":
            dt, limit = tc["dt_s"], "fixed"
        else:
            h = self.ctx.h_m
            vmax = max(st.stats.get("vmax", 0.0), self._boundary_speed)
            amax = st.stats.get("amax", 0.0)   # the limits of forces: the steps' max_dt
            limits = [("dt_max", tc["dt_max_s"]),
                      ("cfl", tc["cfl"] * h / vmax if vmax > 0 else math.inf),
                      ("force", tc["force"] * math.sqrt(h / amax) if amax > 0 else math.inf),
                      ("growth", tc["growth"] * st.dt_s if st.step else tc["dt_s"])]
            for op in self.ops:
                self._where = op.label
                limits.append((op.name, op.max_dt(st.particles)))
            limit, dt = min(limits, key=lambda kv: kv[1])
            if not dt >= tc["dt_min_s"]:
                raise StepFailed(f"the adaptive time step collapsed to {dt:.3e} s, below "
                                 f"time.dt_min_s = {tc['dt_min_s']:g} s (limit: {limit}; "
                                 f"max |v| = {vmax:.4g} m/s, max |a| = {amax:.4g} m/s^2)")
        self._land = None
        if left <= dt * (1.0 + 1e-9):
            dt, limit = left, (limit if left >= dt * (1.0 - 1e-9) else "frame")
            self._land = t_stop  # the step ends exactly on the frame time, not a rounding off
        elif left < 2.0 * dt:   # two even steps rather than a full one and a sliver
            dt, limit = 0.5 * left, "frame"
        st.dt_limit = limit
        return dt

    def advance(self, dt: float | None = None):
        """One time step n -> n+1 of ``dt`` [s] (default the last step): neighbours, then every
        operator in order, then boundaries."""
        st = self.state
        if dt is not None:
            st.dt_s = dt
        p, dt = st.particles, st.dt_s
        re = self.case["particles"]["reorder_every"]
        # Verlet list: pairs closer than 2h may appear during this step only if two particles
        # close the skin between them; bound each one's travel by what it moved since the
        # build plus twice this step's worth at the fastest speed (plus gravity).
        self._where = "neighbour search"
        travel = (self.nbrs.max_displacement(p.position)
                  + 2.0 * (max(st.stats.get("vmax", 0.0), self._boundary_speed)
                           + self._g * dt) * dt)
        if 2.0 * travel >= self.skin:
            self.nbrs.build(p.position)
            if re and st.step - st.reordered_at >= re:
                self.nbrs.fluid_order(p.n_fluid, self._perm)
                p.permute_fluid(self._perm, self._scratch)
                self.nbrs.build(p.position)
                st.reordered_at = st.step
        p.position_n[:] = p.position
        p.velocity_n[:] = p.velocity
        self.ctx.t_s = st.t_s
        self.nbrs.moved()  # the boundaries may have moved particles at the end of the last step
        for op in self.ops:
            self._where = op.label
            p = op(p, self.nbrs, dt)
            if op.moves:
                self.nbrs.moved()
            elif op.changes_density:
                self.nbrs.fields_changed()
        self._where = "boundaries (move)"
        self.boundaries.move(p, st.t_s, dt)
        self._where = "boundaries (enforce)"
        st.corrected += self.boundaries.enforce(p)
        self.nbrs.wrap(p.position)   # through a periodic seam: back into the period
        st.t_s = self._land if self._land is not None else st.t_s + dt
        self._land = None
        st.step += 1

    def _check(self):
        st = self.state
        p = st.particles
        bad, outside, vmax, rmin, rmax, amax = _health(
            p.position, p.velocity, p.velocity_n, p.density, p.n_fluid, self.domain[0],
            self.domain[1], st.dt_s)
        st.stats = {"vmax": vmax, "rho_min": rmin, "rho_max": rmax,
                    "amax": amax if st.step else 0.0}
        if bad:
            return f"{bad} fluid particles have a NaN or infinite velocity or density"
        if outside:
            return f"{outside} fluid particles left the domain {self.domain[0].tolist()} .. {self.domain[1].tolist()}"
        return None

    def energy(self) -> float:
        """The fluid's mechanical energy sum m (|v|^2/2 - g . r) [J, per metre in 2-D], the
        potential measured from the origin."""
        p = self.particles
        return float(_mechanical_energy(p.position, p.velocity, p.mass, self.ctx.gravity_m_s2,
                                        p.n_fluid))

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, path: Path, recorder: Recorder) -> int:
        """Write the whole state to ``path`` (see :mod:`sphframe.checkpoint`); return bytes."""
        from . import __version__
        self._where = "checkpoint"
        arrays, meta = self.state.capture()
        meta.update(version=__version__, recorder=recorder.state_dict())
        if self._gauge_record is not None:
            meta["gauges"] = self._gauge_record.state_dict()
        return checkpoint.write(path, arrays, meta)

    def restore(self, arrays: dict, meta: dict) -> None:
        """Load a checkpoint's state (from :func:`sphframe.checkpoint.read`) into this run."""
        try:
            self.state.restore(arrays, meta)
        except StateMismatch as e:
            raise checkpoint.CheckpointError(f"the checkpoint does not match this case: {e}") \
                from None

    # ------------------------------------------------------------------ the run
    def run(self, resume: dict | None = None):
        """Run to ``time.end_s``; return the summary dict (also written to summary.json).

        ``resume`` is the ``meta`` of the checkpoint this run was restored from with
        :meth:`restore` (:func:`sphframe.api.resume_simulation` does both). Raises
        :class:`RunAborted` if the physics blows up, :class:`PluginFailed` if a plugin raises or
        a file cannot be written, :class:`RunInterrupted` after SIGINT/SIGTERM; in every case
        summary.json is written first, and a last good frame where the state went bad.
        """
        case, st = self.case, self.state
        numba.set_num_threads(threads_for(case["run"]["threads"]))
        self.out_dir.mkdir(parents=True, exist_ok=True)
        if resume is None:
            write_text(self.out_dir / "case.toml", to_toml(case))
        rec = Recorder(self, resume=None if resume is None else resume["recorder"])
        gauges = self._gauge_record = GaugeRecord(
            self, self.gauges, self.out_dir, resume=None if resume is None else resume.get("gauges"))
        schedule = checkpoint.Schedule(case["checkpoint"], self.out_dir, st.t_s)
        status, cause, failed_at, error, extra = "completed", None, None, None, {}
        hard = None         # a second signal stopped the run at once (_StopNow)
        taken = None        # the step whose start state the snapshot holds
        with _stop_signals() as stop:
            try:
                stop.armed = True   # from here a second signal stops at once
                rec.watch_compiles()
                self._hook("sphframe_run_start", sim=self)
                if resume is None:
                    self._check()
                    self._initial_fields()
                rec.start()
                self._where = "gauges"
                gauges.start()
                if resume is None:   # a run killed before its first checkpoint resumes too
                    self._write_checkpoint(schedule, rec)
                while not rec.done():
                    ts = time.perf_counter()
                    self._snapshot.take(st)
                    taken = st.step
                    t_prev, step_prev = st.t_s, st.step
                    problem = failure = None
                    try:
                        dt = self.next_dt(rec.next_stop())
                        self.advance(dt)
                        problem = self._check()
                    except StepFailed as e:
                        problem, st.t_s = e.cause, t_prev
                    except Exception as e:   # a plugin's own error, named by where it was
                        failure = PluginFailed(self._blame(e), _describe(e), t_prev,
                                               step_prev + 1)
                        failure.__cause__ = e
                    if problem or failure:
                        failed_at = st.t_s if problem else t_prev
                        self._snapshot.restore(st)
                        if problem:
                            status, cause = "aborted", problem
                            error = RunAborted(failed_at, step_prev + 1, problem)
                        else:
                            status, cause, error = "failed", str(failure), failure
                        extra["failed_step"] = step_prev + 1
                        self._where = "last good frame"
                        rec.frame(label="last_good")
                        break
                    self._hook("sphframe_step_end", sim=self)
                    self._where = "gauges"
                    gauges.step()
                    self._where = "recorder (run.log, frames)"
                    wrote = rec.step_done(time.perf_counter() - ts)
                    if stop.signal is not None:
                        if not wrote:
                            rec.frame()
                        self._write_checkpoint(schedule, rec)
                        status, cause = "interrupted", f"signal {signal.Signals(stop.signal).name}"
                        error = RunInterrupted(stop.signal, st.t_s, st.step, self.out_dir)
                        break
                    if schedule.due(st.t_s):
                        self._write_checkpoint(schedule, rec)
                if status == "completed":
                    self._write_checkpoint(schedule, rec)
            except _StopNow as e:          # a second SIGINT/SIGTERM, raised where it came
                hard = e
            except PluginFailed as e:      # a hook that raised
                status, cause, error = "failed", str(e), e
            except Exception as e:         # a writer or a checkpoint: a full disk, a bug
                if isinstance(e, OSError):
                    target = f" {e.filename}" if e.filename else ""
                    what = f"cannot write{target}: {e.strerror or e}"
                else:
                    what = _describe(e)
                error = PluginFailed(self._blame(e), what, st.t_s, st.step)
                error.__cause__ = e
                status, cause = "failed", str(error)
            finally:
                stop.armed = False
                rec.close_bar(quiet=hard is not None)
                closing = [(f"gauges ({FILE})", gauges)]
                closing += [(f"writer '{w.name}' (close)", w) for w in self.writers]
                for what, thing in closing:
                    try:
                        thing.close()
                    except Exception as e:   # keep the first error, if any
                        if error is None:
                            status, cause = "failed", f"{what}: {_describe(e)}"
                            error = PluginFailed(what, _describe(e))
        if hard is not None and error is None:
            status, cause, error = _stopped_at_once(self, hard, taken)
        extra["checkpoints"] = {"written": schedule.written, "last_bytes": schedule.bytes,
                                "write_s": schedule.write_s}
        if status == "aborted":
            extra["steps"] = extra["failed_step"]
        try:
            self.summary = rec.summary(status, cause, failed_at, extra)
        except Exception:
            if hard is None:
                raise
            self.summary = None   # stopped in the middle of anything: still stop
        if error is not None:
            raise error
        return self.summary

    def _initial_fields(self):
        """Let every step fill its output fields at t = 0 (see
        :meth:`Operator.initial_fields`). The table built for it is dropped again (``builds``
        back to 0), so that the first step builds and sorts exactly as it always did."""
        p = self.particles
        self.nbrs.build(p.position)
        for op in self.ops:
            self._where = f"step '{op.name}' (initial_fields)"
            op.initial_fields(p, self.nbrs)
        self.nbrs.builds = 0

    def _write_checkpoint(self, schedule, rec):
        t0 = time.perf_counter()
        size = self.save_checkpoint(schedule.path(self.state.step), rec)
        schedule.done(self.state.t_s, size, time.perf_counter() - t0)


def _untyped(table: dict) -> dict:
    """A plugin table's parameters without its ``type`` (which chose the plugin)."""
    return {k: v for k, v in table.items() if k != "type"}


def _describe(e: BaseException) -> str:
    """'ValueError: message' (and where in the plugin's code it was raised)."""
    tb = traceback.extract_tb(e.__traceback__)
    at = f" ({Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(e).__name__}: {e}{at}"


class _StopNow(KeyboardInterrupt):
    """Raised by the signal handler at a second SIGINT/SIGTERM: the run stops at once, from
    wherever the main thread was (a step, numba's compiler, a sleep). Not an ``Exception``,
    so no ``except Exception`` on the way (the time loop's, a plugin's, numba's) holds it;
    the loop turns it into :class:`RunStoppedAtOnce`, and anything that escapes is still a
    KeyboardInterrupt (exit code 130)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class _StopFlag:
    signal = None     # the first SIGINT/SIGTERM: stop after this step
    now = None        # the second one: stopped at once
    armed = False     # whether a second one raises _StopNow (inside the time loop's try)


def _stopped_at_once(sim: Simulation, hard: _StopNow, taken: int | None):
    """(status, cause, error) of a run that a second signal stopped in the middle of a step:
    the state back to the start of that step (for summary.json), and what is kept: the
    newest checkpoint on disk, which ``--resume`` continues from."""
    st = sim.state
    if taken is None:
        during = f"before step {st.step + 1} ({sim._where})"
    elif st.step == taken:       # the step had not completed: back to its start
        during = f"in step {st.step + 1} ({sim._where})"
        try:
            sim._snapshot.restore(st)
        except Exception:   # noqa: BLE001 - for the summary only
            pass
    else:
        during = f"after step {st.step} ({sim._where})"
    kept = checkpoint.listing(sim.out_dir)
    newest = kept[-1] if kept else None
    step = int(newest.stem.rsplit("_", 1)[-1]) if newest is not None else None
    name = signal.Signals(hard.signum).name
    return ("interrupted", f"signal {name} twice: stopped at once {during}",
            RunStoppedAtOnce(hard.signum, st.t_s, st.step, sim.out_dir, during, newest, step))


def _say(text: str) -> None:
    """A line on stderr from a signal handler; over the progress bar's line on a terminal."""
    os.write(2, (("\r\x1b[K" if os.isatty(2) else "") + text + "\n").encode())


@contextmanager
def _stop_signals():
    """While running: SIGINT and SIGTERM ask the loop to stop after the current step; a
    second one stops it at once (:class:`_StopNow` raised in the main thread, wherever it
    is); a third one, while the stopped run writes summary.json, kills it (the default
    action)."""
    flag = _StopFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def ask(signum, frame):
        name = signal.Signals(signum).name
        if flag.signal is None:
            flag.signal = signum
            again = "Ctrl-C" if signum == signal.SIGINT else name
            _say(f"sphframe: {name}: stopping after this step ({again} again stops at once)")
        elif flag.now is None and flag.armed:
            flag.now = signum
            for s in (signal.SIGINT, signal.SIGTERM):
                signal.signal(s, signal.SIG_DFL)
            _say(f"sphframe: {name} again: stopping at once")
            raise _StopNow(signum)

    old = {s: signal.signal(s, ask) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, h in old.items():
            signal.signal(s, h)
