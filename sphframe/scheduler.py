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
from numba import njit, prange

from . import geometry
from .case import to_toml
from .errors import CaseError, RunAborted
from .fileio import write_json, write_text
from .interfaces import BoundarySet, Context
from .kernels import Kernel
from .neighbours import NeighbourList
from .particles import CORE_FIELDS, concatenate

log = logging.getLogger("sphframe")

#: Rough memory per particle used to refuse oversize cases: fields and scratch (~0.6 kB), the
#: Verlet table (48 x 4 B) and the pair table (48 x (4 + 8 dim + 16) B); measured 2.4 kB in 2-D.
BYTES_PER_PARTICLE = 4000


@njit(cache=True, parallel=True)
def _health(pos, vel, rho, n_fluid, lo, hi):
    """(bad count, outside count, max |v|, min rho, max rho) over the fluid block."""
    dim = pos.shape[1]
    bad = 0
    outside = 0
    vmax = 0.0
    rmin = np.inf
    rmax = -np.inf
    for i in prange(n_fluid):
        v2 = 0.0
        out = 0
        for k in range(dim):
            v2 += vel[i, k] * vel[i, k]
            if not (pos[i, k] >= lo[k] and pos[i, k] <= hi[k]):
                out = 1
        if not (v2 == v2) or not (rho[i] == rho[i]):
            bad += 1
        outside += out
        vmax = max(vmax, v2)
        rmin = min(rmin, rho[i])
        rmax = max(rmax, rho[i])
    return bad, outside, math.sqrt(vmax), rmin, rmax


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
        self.nbrs = NeighbourList(dim, p.n, kernel.support + self.skin, lo, hi, kernel=kernel)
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
        box = self.boundaries.interior()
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
            ops.append(op)
        for op in ops:
            op.setup(p)
        return ops

    # ------------------------------------------------------------------ the time loop
    def advance(self):
        """One time step n -> n+1: neighbours, then every operator in order, then boundaries."""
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
        self.boundaries.move(p, self.t, dt)
        self.corrected += self.boundaries.enforce(p)
        self.t += dt
        self.step += 1

    def _check(self):
        p = self.particles
        bad, outside, vmax, rmin, rmax = _health(p.position, p.velocity, p.density, p.n_fluid,
                                                 self.domain[0], self.domain[1])
        self.stats = {"vmax": vmax, "rho_min": rmin, "rho_max": rmax}
        if bad:
            return f"{bad} fluid particles have NaN velocity or density"
        if outside:
            return f"{outside} fluid particles left the domain {self.domain[0].tolist()} .. {self.domain[1].tolist()}"
        return None

    def run(self):
        """Run to ``time.end_s``; return the summary dict (also written to summary.json)."""
        case, p = self.case, self.particles
        numba.set_num_threads(case["run"]["threads"] or numba.config.NUMBA_NUM_THREADS)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        write_text(self.out_dir / "case.toml", to_toml(case))
        logf = open(self.out_dir / "run.log", "w")
        logf.write(f"# sphframe run of {self.source}: {p.n} particles ({p.n_fluid} fluid), "
                   f"dt = {self.dt:g} s, dx = {self.ctx.dx_m:g} m, h = {self.ctx.h_m:g} m\n"
                   "# step t_s dt_s vmax_m_s rho_min/rho0 rho_max/rho0 cfl corrected_total\n")
        t_end, interval = case["time"]["end_s"], case["output"]["interval_s"]
        n_steps = max(0, int(math.ceil(t_end / self.dt - 1e-9)))
        if case["run"]["max_steps"]:
            n_steps = min(n_steps, case["run"]["max_steps"])
        self.plugins.hook.sphframe_run_start(sim=self)
        self._check()
        for w in self.writers:
            w.write(p, self.t, self.step)
        next_out = interval
        frames = 1
        bar = None
        if case["output"]["progress"] and sys.stderr.isatty():
            from tqdm import tqdm
            bar = tqdm(total=n_steps, unit="step", desc=case["case"]["name"], leave=False)
        status, cause, first_step_s, failed_at = "completed", None, 0.0, None
        rho0 = self.ctx.rho0_kg_m3
        t_loop = time.perf_counter()
        try:
            for _ in range(n_steps):
                ts = time.perf_counter()
                self.advance()
                if self.step == 1:
                    first_step_s = time.perf_counter() - ts
                problem = self._check()
                if problem:
                    status, cause, failed_at = "aborted", problem, self.t
                    for k, arr in self._backup.items():
                        p[k][:] = arr
                    self.t -= self.dt  # back to the last good state, which is written below
                    for w in self.writers:
                        w.write(p, self.t, self.step - 1, label="last_good")
                    break
                self.plugins.hook.sphframe_step_end(sim=self)
                if self.step % case["output"]["log_every"] == 0 or self.step == n_steps:
                    s = self.stats
                    logf.write(f"{self.step} {self.t:.6f} {self.dt:.3e} {s['vmax']:.4e} "
                               f"{s['rho_min'] / rho0:.5f} {s['rho_max'] / rho0:.5f} "
                               f"{s['vmax'] * self.dt / self.ctx.h_m:.3f} {self.corrected}\n")
                    logf.flush()
                if self.t >= next_out - 1e-9 * interval or self.step == n_steps:
                    for w in self.writers:
                        w.write(p, self.t, self.step)
                    frames += 1
                    while next_out <= self.t + 1e-9 * interval:
                        next_out += interval
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
            loop_s = time.perf_counter() - t_loop
            for w in self.writers:
                w.close()
        steady_s = max(loop_s - first_step_s, 1e-12)
        steady_steps = max(self.step - 1, 0)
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
            "dt_s": self.dt,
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
        }
        self.plugins.hook.sphframe_run_end(sim=self, summary=summary)
        write_json(self.out_dir / "summary.json", summary)
        logf.write(f"# {status}{': ' + cause if cause else ''}\n")
        logf.close()
        self.summary = summary
        if status == "aborted":
            raise RunAborted(failed_at, self.step, cause)
        return summary
