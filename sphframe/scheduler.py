"""The scheduler: builds the step pipeline from a resolved case and runs the time loop.

One time step reads like the paper's algorithm: the case's ``scheme.steps`` operators are applied
in order, ``particles = op(particles, nbrs, dt)``. The scheduler owns time, the neighbour table,
output cadence, health checks and the hooks around every step; it knows no physics law.
"""

from __future__ import annotations

import logging
import math
import os
import sys
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit

from . import geometry
from .case import to_toml
from .errors import CaseError, RunAborted, StepFailed
from .fileio import write_json, write_text
from .interfaces import BoundarySet, Context
from .kernels import Kernel
from .neighbours import NeighbourList
from .particles import CORE_FIELDS, concatenate
from .threads import threads_for

log = logging.getLogger("sphframe")

#: Rough memory per particle used to refuse oversize cases: fields and scratch (~0.6 kB), the
#: Verlet table (48 x 4 B) and the pair table (48 x (4 + 8 dim + 16) B); measured 2.4 kB in 2-D.
BYTES_PER_PARTICLE = 4000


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
        if not (v2 == v2) or not (rho[i] == rho[i]):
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
    """A prepared run: particles, neighbour table, pipeline, writers (see :meth:`run`)."""

    def __init__(self, case: dict, plugins, source: str, out_dir: Path | None = None):
        t0 = time.perf_counter()
        self.case, self.plugins, self.source = case, plugins, source
        self.out_dir = Path(out_dir or case["output"]["dir"])
        pc, fl = case["particles"], case["fluid"]
        dim, dx = pc["dim"], pc["dx_m"]
        if len(case["physics"]["gravity_m_s2"]) != dim:
            raise CaseError(source, "physics.gravity_m_s2", f"needs {dim} entries")
        kernel = Kernel(pc["kernel"], dim, pc["h_over_dx"] * dx)
        self.ctx = Context(dim=dim, dx_m=dx, h_m=kernel.h, kernel=kernel,
                           rho0_kg_m3=fl["rho0_kg_m3"],
                           gravity_m_s2=np.asarray(case["physics"]["gravity_m_s2"], float),
                           case=case, source=source, plugins=plugins)
        if "rheology" in case:
            law = plugins.rheology.get(case["rheology"]["law"])
            params = {k: v for k, v in case["rheology"].items() if k != "law"}
            self.ctx.rheology = law(params=params)
        bounds = [plugins.boundaries.get(name)(params=p, ctx=self.ctx, name=name)
                  for name, p in case["boundaries"].items()]
        self.ctx.boundaries = self.boundaries = BoundarySet(bounds)
        plugins.hook.sphframe_configure(case=case)

        self._check_size(bounds)
        self._check_fluid_inside()
        blocks = [geometry.fluid_block(b["lo_m"], b["hi_m"], dx, fl["rho0_kg_m3"],
                                       self.ctx.gravity_m_s2, fl["initial_pressure"] == "hydrostatic")
                  for b in fl["blocks"]]
        owned = []
        for b in bounds:
            bb = b.blocks()
            owned.append(bb)
            blocks.extend(bb)
        self.particles = p = concatenate(dim, blocks)
        for b, bb in zip(bounds, owned):
            b.setup(p, [blk["_start"] for blk in bb])
        if fl["initial_pressure"] == "hydrostatic":
            geometry.extend_hydrostatic(p, fl["rho0_kg_m3"], self.ctx.gravity_m_s2)

        self.ops = self._build_pipeline()
        self.dt = case["time"]["dt_s"]
        self.t = 0.0
        self.step = 0
        self.skin = pc["skin_over_dx"] * dx
        lo, hi = self._domain()
        self.domain = (lo, hi)
        # an open side (inf) is not a bound for the cell grid: it spans the particles at start
        margin = case["run"]["domain_margin_m"]
        grid_lo = np.where(np.isfinite(lo), lo, p.position.min(axis=0) - margin)
        grid_hi = np.where(np.isfinite(hi), hi, p.position.max(axis=0) + margin)
        self.nbrs = NeighbourList(dim, p.n, kernel.support + self.skin, grid_lo, grid_hi,
                                  kernel=kernel)
        self._perm = np.empty(p.n_fluid, dtype=np.int64)
        self._reordered = -10 ** 9
        self._g = float(np.linalg.norm(self.ctx.gravity_m_s2))
        self._scratch = {}
        self._backup = {k: p[k].copy() for k in ("position", "velocity", "pressure", "density")}
        self.writers = [plugins.writers.get(w)(params=case["writers"][w], ctx=self.ctx,
                                               out_dir=self.out_dir)
                        for w in case["output"]["writers"]]
        self.setup_s = time.perf_counter() - t0
        self.stats = {}
        self.dt_limit = case["time"]["step"]
        self._land = None
        self.corrected = 0

    # ------------------------------------------------------------------ set-up helpers
    def _check_size(self, bounds):
        dx = self.ctx.dx_m
        n = sum(geometry.block_count(b["lo_m"], b["hi_m"], dx) for b in self.case["fluid"]["blocks"])
        n += sum(b.count() for b in bounds)
        limit = self.case["run"]["memory_limit_gib"] * 2 ** 30
        if not limit:
            limit = 0.8 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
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
            op = cls(params=self.case["steps"][name], ctx=self.ctx)
            op.name = name
            op.moves = "position" in cls.writes  # its pair geometry must then be recomputed
            op.changes_density = "density" in cls.writes  # quantities derived from it too
            ops.append(op)
        for op in ops:
            op.setup(p)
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
        Sets ``self.dt_limit`` to the name of the limit that decided."""
        tc = self.case["time"]
        left = t_stop - self.t
        if tc["step"] == "fixed":
            dt, limit = tc["dt_s"], "fixed"
        else:
            h = self.ctx.h_m
            vmax = self.stats.get("vmax", 0.0)
            amax = max(self.stats.get("amax", 0.0), self._g)
            limits = [("dt_max", tc["dt_max_s"]),
                      ("cfl", tc["cfl"] * h / vmax if vmax > 0 else math.inf),
                      ("force", tc["force"] * math.sqrt(h / amax) if amax > 0 else math.inf),
                      ("growth", tc["growth"] * self.dt if self.step else tc["dt_s"])]
            for op in self.ops:
                limits.append((op.name, op.max_dt(self.particles)))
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
        self.dt_limit = limit
        return dt

    def advance(self, dt: float | None = None):
        """One time step n -> n+1 of ``dt`` [s] (default ``self.dt``): neighbours, then every
        operator in order, then boundaries."""
        if dt is not None:
            self.dt = dt
        p, dt = self.particles, self.dt
        re = self.case["particles"]["reorder_every"]
        # Verlet list: pairs closer than 2h may appear during this step only if two particles
        # close the skin between them; bound each one's travel by what it moved since the
        # build plus twice this step's worth at the fastest speed (plus gravity).
        travel = (self.nbrs.max_displacement(p.position)
                  + 2.0 * (self.stats.get("vmax", 0.0) + self._g * dt) * dt)
        if 2.0 * travel >= self.skin:
            self.nbrs.build(p.position)
            if re and self.step - self._reordered >= re:
                self.nbrs.fluid_order(p.n_fluid, self._perm)
                p.permute_fluid(self._perm, self._scratch)
                self.nbrs.build(p.position)
                self._reordered = self.step
        # the state to fall back on if this step goes bad (taken after any reordering, so it
        # matches the particle order the other fields have)
        for k, arr in self._backup.items():
            arr[:] = p[k]
        p.position_n[:] = p.position
        p.velocity_n[:] = p.velocity
        self.ctx.t_s = self.t
        self.nbrs.moved()  # the boundaries may have moved particles at the end of the last step
        for op in self.ops:
            p = op(p, self.nbrs, dt)
            if op.moves:
                self.nbrs.moved()
            elif op.changes_density:
                self.nbrs.fields_changed()
        self.boundaries.move(p, self.t, dt)
        self.corrected += self.boundaries.enforce(p)
        self.t = self._land if self._land is not None else self.t + dt
        self._land = None
        self.step += 1

    def _check(self):
        p = self.particles
        bad, outside, vmax, rmin, rmax, amax = _health(
            p.position, p.velocity, p.velocity_n, p.density, p.n_fluid, self.domain[0],
            self.domain[1], self.dt)
        self.stats = {"vmax": vmax, "rho_min": rmin, "rho_max": rmax,
                      "amax": amax if self.step else 0.0}
        if bad:
            return f"{bad} fluid particles have NaN velocity or density"
        if outside:
            return f"{outside} fluid particles left the domain {self.domain[0].tolist()} .. {self.domain[1].tolist()}"
        return None

    def energy(self) -> float:
        """The fluid's mechanical energy sum m (|v|^2/2 - g . r) [J, per metre in 2-D], the
        potential measured from the origin."""
        p = self.particles
        return float(_mechanical_energy(p.position, p.velocity, p.mass, self.ctx.gravity_m_s2,
                                        p.n_fluid))

    def run(self):
        """Run to ``time.end_s``; return the summary dict (also written to summary.json)."""
        case, p = self.case, self.particles
        numba.set_num_threads(threads_for(case["run"]["threads"]))
        self.out_dir.mkdir(parents=True, exist_ok=True)
        write_text(self.out_dir / "case.toml", to_toml(case))
        reports = [(op, f"{op.name}.{k}") for op in self.ops for k in op.report_keys]
        report_names = [name for _, name in reports]
        logf = open(self.out_dir / "run.log", "w")
        step_text = self.step_text()
        logf.write(f"# sphframe run of {self.source}: {p.n} particles ({p.n_fluid} fluid), "
                   f"{step_text}, dx = {self.ctx.dx_m:g} m, h = {self.ctx.h_m:g} m\n"
                   "# step t_s dt_s dt_limit vmax_m_s rho_min/rho0 rho_max/rho0 cfl "
                   "corrected_total" + "".join(f" {n}" for n in report_names) + "\n")
        t_end, interval = case["time"]["end_s"], case["output"]["interval_s"]
        max_steps = case["run"]["max_steps"]
        self.plugins.hook.sphframe_run_start(sim=self)
        self._check()
        for w in self.writers:
            w.write(p, self.t, self.step)
        e0 = self.energy()
        energy_t, energy_e = [0.0], [1.0]
        frame_no = 1
        next_out = min(interval, t_end)
        frames = 1
        bar = None
        if case["output"]["progress"] and sys.stderr.isatty():
            from tqdm import tqdm
            bar = tqdm(total=t_end, unit="s", desc=case["case"]["name"], leave=False,
                       bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s [{elapsed}<{remaining}]")
        status, cause, first_step_s, failed_at = "completed", None, 0.0, None
        rho0 = self.ctx.rho0_kg_m3
        sums = np.zeros(len(reports))
        peaks = np.zeros(len(reports))
        dts = [math.inf, 0.0]
        eps = 1e-9 * interval
        t_loop = time.perf_counter()
        try:
            while self.t < t_end - eps and not (max_steps and self.step >= max_steps):
                ts = time.perf_counter()
                t_prev, step_prev = self.t, self.step
                try:
                    dt = self.next_dt(min(next_out, t_end))
                    self.advance(dt)
                    problem = self._check()
                except StepFailed as e:
                    problem = e.cause
                    self.t, self.step = t_prev, step_prev + 1
                if self.step == 1:
                    first_step_s = time.perf_counter() - ts
                if problem:
                    status, cause, failed_at = "aborted", problem, self.t
                    for k, arr in self._backup.items():
                        p[k][:] = arr
                    self.t = t_prev  # back to the last good state, which is written below
                    for w in self.writers:
                        w.write(p, self.t, self.step - 1, label="last_good")
                    break
                dts[0], dts[1] = min(dts[0], self.dt), max(dts[1], self.dt)
                values = [v for op in self.ops for v in op.report()]
                for k, v in enumerate(values):
                    sums[k] += v
                    peaks[k] = max(peaks[k], v)
                self.plugins.hook.sphframe_step_end(sim=self)
                at_frame = self.t >= next_out - eps
                last = self.t >= t_end - eps or (max_steps and self.step >= max_steps)
                if self.step % case["output"]["log_every"] == 0 or last:
                    s = self.stats
                    logf.write(f"{self.step} {self.t:.6f} {self.dt:.3e} {self.dt_limit} "
                               f"{s['vmax']:.4e} {s['rho_min'] / rho0:.5f} "
                               f"{s['rho_max'] / rho0:.5f} "
                               f"{s['vmax'] * self.dt / self.ctx.h_m:.3f} {self.corrected}"
                               + "".join(f" {v:.4g}" for v in values) + "\n")
                    logf.flush()
                if at_frame or last:
                    for w in self.writers:
                        w.write(p, self.t, self.step)
                    frames += 1
                    energy_t.append(self.t)
                    energy_e.append(self.energy() / e0 if e0 else 0.0)
                    while next_out <= self.t + eps and next_out < t_end:
                        frame_no += 1
                        next_out = min(frame_no * interval, t_end)
                if bar is not None:
                    bar.update(self.dt)
        finally:
            if bar is not None:
                bar.close()
            loop_s = time.perf_counter() - t_loop
            for w in self.writers:
                w.close()
        steady_s = max(loop_s - first_step_s, 1e-12)
        steady_steps = max(self.step - 1, 0)
        n_ok = max(self.step - (1 if status == "aborted" else 0), 1)
        summary = {
            "case": case["case"]["name"],
            "source": self.source,
            "status": status,
            "cause": cause,
            "failed_at_s": failed_at,
            "particles": int(p.n),
            "fluid_particles": int(p.n_fluid),
            "dim": p.dim,
            "dx_m": self.ctx.dx_m,
            "time_step": case["time"]["step"],
            "dt_s": self.dt,
            "dt_min_s": dts[0] if self.step else None,
            "dt_max_s": dts[1] if self.step else None,
            "steps": int(self.step),
            "t_end_s": float(self.t),
            "frames": frames,
            "setup_s": self.setup_s,
            "first_step_s": first_step_s,
            "wall_s": self.setup_s + loop_s,
            "stepping_s": loop_s,
            "particle_steps_per_s": p.n * steady_steps / steady_s if steady_steps else 0.0,
            "threads": numba.get_num_threads(),
            "neighbour_builds": self.nbrs.builds,
            "fluid_outside_walls": int(self.boundaries.outside(p)),
            "wall_corrections": int(self.corrected),
            "boundaries": self.boundaries.diagnostics(),
            "vmax_m_s": float(self.stats.get("vmax", 0.0)),
            "fluid_mass": float(p.mass[: p.n_fluid].sum()),
            "solver": {name: {"mean": float(sums[k] / n_ok), "max": float(peaks[k])}
                       for k, name in enumerate(report_names)},
            "energy": {"what": "fluid kinetic + potential energy over its initial value, "
                               "at every frame (potential from the origin)",
                       "E0_J": e0, "t_s": energy_t, "E_over_E0": energy_e,
                       "max_E_over_E0": max(energy_e)},
        }
        self.plugins.hook.sphframe_run_end(sim=self, summary=summary)
        write_json(self.out_dir / "summary.json", summary)
        logf.write(f"# {status}{': ' + cause if cause else ''}\n")
        logf.close()
        self.summary = summary
        if status == "aborted":
            raise RunAborted(failed_at, self.step, cause)
        return summary
