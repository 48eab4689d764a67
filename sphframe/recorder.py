"""The run's record: when frames are written, ``run.log``, the progress bar and ``summary.json``.

The time loop (:class:`sphframe.scheduler.Simulation`) asks the :class:`Recorder` where the
next frame is (steps land on it exactly), hands it every completed step, and lets it write
the summary when the run ends, whatever the reason. Its counters are part of a checkpoint
(:meth:`Recorder.state_dict`), so a resumed run's log, frames and summary carry on where the
checkpoint left them.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import threading
import time
from pathlib import Path

import numba
import numpy as np

from .compilewatch import CompileWatch, Ticker
from .fileio import write_json

#: The progress bar, without and with the time left: that is shown once the step rate is
#: measured (:data:`RATE_STEPS` steps and :data:`RATE_S` seconds after the last compile).
BAR = "{l_bar}{bar}| {n:.3f}/{total:.3f} s [{elapsed}]"
BAR_ETA = "{l_bar}{bar}| {n:.3f}/{total:.3f} s [{elapsed}<{remaining}]"
RATE_STEPS, RATE_S = 3, 1.0
RATE_LONG_S = 5.0   # ... or one step at least, that took this long
RESTART_S = 0.1     # a step that compiled this long starts the rate's measurement again
NOTICE_S = 1.0      # the notice of numba compiling comes after it compiled this long ...
TICK_S = 0.5        # ... and is brought up to date this often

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
        self.compiles = None      # a CompileWatch while the loop runs (the main thread's)
        self._ticker = None
        self._screen = threading.Lock()   # the bar or the compile line: one writer at a time
        self._line = False        # our compile line is on the terminal (no bar yet)
        self._live = False        # the compile notice is a line kept up to date
        self._shown = False       # the notice of the open phase of compiling is up
        self._seen = 0.0          # seconds compiling, at the end of the last step
        self._mark = None         # (step, t_s, wall) where the step rate is measured from
        self._events = 0          # compile events, at the end of the last step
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
            with self._screen:
                self._clear_line()
                self.bar = _progress_bar(total=self.t_end, initial=sim.state.t_s, unit="s",
                                         desc=case["case"]["name"], leave=False,
                                         bar_format=BAR)
        self._show_compiling()
        self.t_loop = time.perf_counter()
        self._mark = (sim.state.step, sim.state.t_s, self.t_loop)

    # ------------------------------------------------------------------ numba compiling
    def watch_compiles(self) -> None:
        """From now until :meth:`close_bar`, say when numba compiles kernels (a cache miss:
        the first run after an install or upgrade), once it has compiled for
        :data:`NOTICE_S`: where the progress bar is, a line kept up to date (the kernel, the
        time so far); else a line when it starts and one when it ends. In the main thread
        only (a sweep's members run quietly)."""
        if threading.current_thread() is not threading.main_thread() or self.compiles:
            return
        self._live = bool(self.sim.case["output"]["progress"]) and sys.stderr.isatty()
        self.compiles = CompileWatch()
        self.compiles.opened = self._compile_opened
        self.compiles.start()

    def _compile_opened(self) -> None:
        """A phase of compiling began (called inside numba's compiler)."""
        self._shown = False
        if self._ticker is None:
            self._ticker = Ticker(self._show_compiling, TICK_S)

    def _compile_text(self) -> str:
        w = self.compiles
        n = w.kernels
        return (f"compiling numba kernels (first run only: numba caches them) "
                f"{w.phase_s():.0f} s, {n} so far: {w.current}")

    def _show_compiling(self) -> None:
        """Put the compile notice up, or refresh it (from the ticker's thread; never waits)."""
        w = self.compiles
        if w is None or not self._screen.acquire(blocking=False):
            return
        try:
            if not w.compiling or not (self._shown or w.phase_s() >= NOTICE_S):
                return
            first, self._shown = not self._shown, True
            if not self._live:
                if first:
                    print(f"sphframe: compiling numba kernels (now {w.current}); only the "
                          "first run does, numba caches them ...", file=sys.stderr, flush=True)
                return
            text = self._compile_text()
            if self.bar is not None:
                self.bar.bar_format = "{l_bar} " + text.replace("{", "{{").replace("}", "}}")
                self.bar.refresh(nolock=True)    # never wait on the bar's lock here
            else:
                width = max(_columns() - 1, 20)
                line = f"{self.sim.case['case']['name']}: {text}"
                sys.stderr.write("\r" + line[:width] + "\x1b[K")
                sys.stderr.flush()
                self._line = True
        finally:
            self._screen.release()

    def _clear_line(self) -> None:
        if self._line:
            sys.stderr.write("\r\x1b[K")
            sys.stderr.flush()
            self._line = False

    def _compile_closed(self, say: bool = True) -> None:
        """The phase of compiling is over: the bar as it was, and how long it took (if the
        notice was up)."""
        with self._screen:
            n, seconds = self.compiles.close_phase()
            say = say and self._shown
            self._shown = False
            msg = (f"sphframe: compiled {n} numba kernel{'s' if n != 1 else ''} in "
                   f"{seconds:.1f} s (cached: the next runs load them)")
            if self.bar is not None:
                self.bar.bar_format = BAR_ETA if self.bar.rate_s else BAR
                if say:
                    self.bar.write(msg, file=sys.stderr)
            else:
                self._clear_line()
                if say:
                    print(msg, file=sys.stderr, flush=True)

    def _rate(self, now: float) -> float | None:
        """Simulated seconds per wall second since the last step that compiled, once
        measured: over :data:`RATE_STEPS` steps and :data:`RATE_S` seconds at least (or
        one step of :data:`RATE_LONG_S`)."""
        if self._mark is None:
            return None
        step, t_s, wall = self._mark
        st = self.sim.state
        steps, seconds = st.step - step, now - wall
        if not ((steps >= RATE_STEPS and seconds >= RATE_S)
                or (steps >= 1 and seconds >= RATE_LONG_S)) or st.t_s <= t_s:
            return None
        return (st.t_s - t_s) / seconds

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
        now = time.perf_counter()
        w = self.compiles
        if w is not None:
            seconds, events = w.seconds(), w.events
            if seconds - self._seen >= RESTART_S:   # numba compiled in this step: the rate
                self._mark = (st.step, st.t_s, now)   # is measured from here
            self._seen = seconds
            if w.compiling and not w.depth and events == self._events:
                self._compile_closed()          # a step that compiled nothing: it is over
            self._events = events
        if self.bar is not None:
            rate = self._rate(now)
            self.bar.rate_s = rate
            if not self._shown:   # (else the ticker shows the compile notice)
                self.bar.bar_format = BAR_ETA if rate else BAR
            self.bar.update(st.dt_s)
        return wrote

    def close_bar(self, quiet: bool = False) -> None:
        """Close the progress bar and stop watching numba compile (the end of the loop);
        ``quiet``: without the closing line of a compile (a run stopped at once)."""
        if self._ticker is not None:
            self._ticker.stop()
            self._ticker = None
        w = self.compiles
        if w is not None:
            w.close()
            if w.compiling:
                self._compile_closed(say=not (w.depth or quiet))
            self.compiles = None
        with self._screen:
            self._clear_line()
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


def _columns() -> int:
    try:
        return os.get_terminal_size(sys.stderr.fileno()).columns
    except (OSError, ValueError, AttributeError):
        return shutil.get_terminal_size().columns


def _progress_bar(**kwargs):
    """A tqdm bar whose time left comes from :attr:`rate_s` [simulated s per wall s], the
    rate measured after numba compiled (tqdm's own average counts the compile in)."""
    from tqdm import tqdm

    class Bar(tqdm):
        rate_s = None

        @property
        def format_dict(self):
            d = super().format_dict
            d["rate"] = self.rate_s
            return d

    return Bar(**kwargs)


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
