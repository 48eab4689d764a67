"""The run's record: when frames are written, ``run.log``, the progress bar and ``summary.json``.

The time loop (:class:`sphframe.scheduler.Simulation`) asks the :class:`Recorder` where the
next frame is (steps land on it exactly), hands it every completed step, and lets it write
the summary when the run ends, whatever the reason. Its counters are part of a checkpoint
(:meth:`Recorder.state_dict`), so a resumed run's log, frames and summary carry on where the
checkpoint left them.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numba
import numpy as np

from .fileio import write_json

#: What the statuses of summary.json mean (also in docs/user-guide.md).
STATUSES = {
    "completed": "ran to time.end_s (or run.max_steps)",
    "aborted": "the physics blew up (NaN, escaped particles, a solver that failed)",
    "failed": "a plugin raised an error or a file could not be written",
    "interrupted": "stopped by SIGINT/SIGTERM; resume with sphframe run --resume",
}


class Recorder:
    """Frames, log and summary of one run into ``out_dir``.

    ``sim`` is the :class:`Simulation`; the recorder reads its state and calls its writers.
    """

    def __init__(self, sim, resume: dict | None = None):
        self.sim = sim
        case = sim.case
        self.t_end = case["time"]["end_s"]
        self.interval = case["output"]["interval_s"]
        self.eps = 1e-9 * self.interval
        self.reports = [(op, f"{op.name}.{k}") for op in sim.ops for k in op.report_keys]
        self.report_names = [name for _, name in self.reports]
        self.log_path = Path(sim.out_dir) / "run.log"
        self.bar = None
        self.t_loop = None
        if resume is None:
            self.frame_no = 1
            self.next_out = min(self.interval, self.t_end)
            self.frames = 0
            self.e0 = sim.energy()
            self.energy_t, self.energy_e = [], []
            self.sums = [0.0] * len(self.reports)
            self.peaks = [0.0] * len(self.reports)
            self.dts = [math.inf, 0.0]
            self.first_step_s = 0.0
            self.stepping_s = 0.0     # over earlier sessions of a resumed run
            self.setup_s = sim.setup_s
            self.sessions = 1
            self.log = open(self.log_path, "w")
            self._header()
        else:
            self.__dict__.update({k: resume[k] for k in self.STATE_KEYS})
            self.sessions += 1
            self.setup_s += sim.setup_s
            self.log = open(self.log_path, "r+")
            self.log.truncate(resume["log_bytes"])   # lines past the checkpoint come again
            self.log.seek(0, 2)

    STATE_KEYS = ("frame_no", "next_out", "frames", "e0", "energy_t", "energy_e", "sums",
                  "peaks", "dts", "first_step_s", "stepping_s", "setup_s", "sessions")

    def state_dict(self) -> dict:
        """The counters a resumed run needs (JSON values), and the length of run.log."""
        self.log.flush()
        out = {k: getattr(self, k) for k in self.STATE_KEYS}
        out["stepping_s"] = self.stepping_s + self._loop_s()
        out["log_bytes"] = self.log.tell()
        out["threads"] = numba.get_num_threads()
        return out

    def _loop_s(self) -> float:
        return time.perf_counter() - self.t_loop if self.t_loop is not None else 0.0

    def _header(self):
        sim = self.sim
        p = sim.particles
        self.log.write(f"# sphframe run of {sim.source}: {p.n} particles ({p.n_fluid} fluid), "
                       f"{sim.step_text()}, dx = {sim.ctx.dx_m:g} m, h = {sim.ctx.h_m:g} m\n"
                       "# step t_s dt_s dt_limit vmax_m_s rho_min/rho0 rho_max/rho0 cfl "
                       "corrected_total" + "".join(f" {n}" for n in self.report_names) + "\n")

    # ------------------------------------------------------------------ during the run
    def start(self) -> None:
        """Before the first step of this session: frame 0 (a new run), the progress bar."""
        sim = self.sim
        if self.frames == 0:
            self.frame()
        case = sim.case
        if case["output"]["progress"] and sys.stderr.isatty():
            from tqdm import tqdm
            self.bar = tqdm(total=self.t_end, initial=sim.state.t_s, unit="s",
                            desc=case["case"]["name"], leave=False,
                            bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s "
                                       "[{elapsed}<{remaining}]")
        self.t_loop = time.perf_counter()

    def next_stop(self) -> float:
        """The time the next step must not pass [s]: the next frame, or the end."""
        return min(self.next_out, self.t_end)

    def done(self) -> bool:
        """Whether the run has reached its end (time.end_s or run.max_steps)."""
        st, max_steps = self.sim.state, self.sim.case["run"]["max_steps"]
        return st.t_s >= self.t_end - self.eps or bool(max_steps and st.step >= max_steps)

    def frame(self, label: str | None = None) -> None:
        """Write a frame of the current state with every writer."""
        sim, st = self.sim, self.sim.state
        for w in sim.writers:
            sim._where = f"writer '{w.name}'"
            w.write(st.particles, st.t_s, st.step, label=label)
        if label is None:
            self.frames += 1
            self.energy_t.append(st.t_s)
            e = sim.energy()
            self.energy_e.append(e / self.e0 if self.e0 else 0.0)

    def step_done(self, step_s: float) -> bool:
        """Record a completed step (log line, frame when due); return whether a frame was
        written."""
        sim, st = self.sim, self.sim.state
        if st.step == 1:
            self.first_step_s = step_s
        self.dts[0], self.dts[1] = min(self.dts[0], st.dt_s), max(self.dts[1], st.dt_s)
        values = [v for op in sim.ops for v in op.report()]
        for k, v in enumerate(values):
            self.sums[k] += v
            self.peaks[k] = max(self.peaks[k], v)
        last = self.done()
        if st.step % sim.case["output"]["log_every"] == 0 or last:
            s, rho0 = st.stats, sim.ctx.rho0_kg_m3
            self.log.write(f"{st.step} {st.t_s:.6f} {st.dt_s:.3e} {st.dt_limit} "
                           f"{s['vmax']:.4e} {s['rho_min'] / rho0:.5f} "
                           f"{s['rho_max'] / rho0:.5f} "
                           f"{s['vmax'] * st.dt_s / sim.ctx.h_m:.3f} {st.corrected}"
                           + "".join(f" {v:.4g}" for v in values) + "\n")
            self.log.flush()
        wrote = False
        if st.t_s >= self.next_out - self.eps or last:
            self.frame()
            wrote = True
            while self.next_out <= st.t_s + self.eps and self.next_out < self.t_end:
                self.frame_no += 1
                self.next_out = min(self.frame_no * self.interval, self.t_end)
        if self.bar is not None:
            self.bar.update(st.dt_s)
        return wrote

    def close_bar(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    # ------------------------------------------------------------------ at the end
    def summary(self, status: str, cause: str | None, failed_at: float | None,
                extra: dict | None = None) -> dict:
        """Write summary.json and the closing line of run.log; return the summary."""
        sim, st = self.sim, self.sim.state
        p = st.particles
        loop_s = self._loop_s()
        total_s = self.stepping_s + loop_s
        steady_s = max(total_s - self.first_step_s, 1e-12)
        steady_steps = max(st.step - 1, 0)
        n_ok = max(st.step, 1)
        summary = {
            "case": sim.case["case"]["name"],
            "source": sim.source,
            "status": status,
            "cause": cause,
            "failed_at_s": failed_at,
            "particles": int(p.n),
            "fluid_particles": int(p.n_fluid),
            "dim": p.dim,
            "dx_m": sim.ctx.dx_m,
            "time_step": sim.case["time"]["step"],
            "dt_s": st.dt_s or sim.case["time"]["dt_s"],
            "dt_min_s": self.dts[0] if st.step else None,
            "dt_max_s": self.dts[1] if st.step else None,
            "steps": int(st.step),
            "t_end_s": float(st.t_s),
            "frames": self.frames,
            "sessions": self.sessions,
            "setup_s": self.setup_s,
            "first_step_s": self.first_step_s,
            "wall_s": self.setup_s + total_s,
            "stepping_s": total_s,
            "particle_steps_per_s": p.n * steady_steps / steady_s if steady_steps else 0.0,
            "threads": numba.get_num_threads(),
            "neighbour_builds": sim.nbrs.builds,
            "fluid_outside_walls": int(sim.boundaries.outside(p)),
            "wall_corrections": int(st.corrected),
            "boundaries": sim.boundaries.diagnostics(),
            "vmax_m_s": float(st.stats.get("vmax", 0.0)),
            "fluid_mass": float(p.mass[: p.n_fluid].sum()),
            "solver": {name: {"mean": float(self.sums[k] / n_ok), "max": float(self.peaks[k])}
                       for k, name in enumerate(self.report_names)},
            "energy": {"what": "fluid kinetic + potential energy over its initial value, "
                               "at every frame (potential from the origin)",
                       "E0_J": self.e0, "t_s": self.energy_t, "E_over_E0": self.energy_e,
                       "max_E_over_E0": max(self.energy_e) if self.energy_e else 1.0},
        }
        summary.update(extra or {})
        try:
            sim.plugins.hook.sphframe_run_end(sim=sim, summary=summary)
        finally:
            write_json(Path(sim.out_dir) / "summary.json", _finite_json(summary))
            self.log.write(f"# {status}{': ' + cause if cause else ''}\n")
            self.log.close()
        return summary


def _finite_json(obj):
    """``obj`` with non-finite floats as None: summary.json is strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_json(v) for v in obj]
    if isinstance(obj, np.floating):
        return _finite_json(float(obj))
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
