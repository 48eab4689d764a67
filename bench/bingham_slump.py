"""The Bingham slump (cases/bingham_slump.toml): wall time with the implicit viscous step
against the explicit one, and the final shape against the plastic solution. Never part of
the tests (tests/test_bingham.py asserts the run-out and the stop).

    python bench/bingham_slump.py [--explicit-steps 1000]

Runs the case as shipped (implicit viscosity, adaptive dt at the CFL/force limits) to its end,
then the same case with ``steps.viscosity.integration = "explicit"``, whose adaptive step is
then the explicit viscous limit 0.125 h^2 rho / (mu_p + tau_y m), for ``--explicit-steps``
steps only: its wall time to the end is extrapolated from its time per step and its step.
Both in this process, one after the other, on the same machine. Writes
docs/img/bingham_slump.png (final shape against h dh/dx = tau_y/(rho g), the front against
time) and bench/results/bingham_slump.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import sphframe

ROOT = Path(__file__).resolve().parents[1]
G = 9.81


def cpu_times():
    """(total, steal) jiffies of the machine (Linux /proc/stat), for the steal a run saw."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    except OSError:
        return None
    return sum(fields), fields[7] if len(fields) > 7 else 0


class Record:
    def __init__(self):
        self.t, self.front, self.initial = [], [], None

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        p = sim.particles
        if self.initial is None:
            self.initial = p.position[: p.n_fluid].copy()
        self.t.append(sim.t)
        self.front.append(float(p.position[: p.n_fluid, 0].max()))


def surface(pos, dx):
    """Column tops: x of each particle column [m] and the height of its top edge [m]."""
    k = np.round(pos[:, 0] / dx - 0.5)
    cols = np.unique(k)
    return ((cols + 0.5) * dx, np.array([pos[k == c, 1].max() + dx / 2 for c in cols]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--explicit-steps", type=int, default=1000)
    args = ap.parse_args()
    cpu0 = cpu_times()
    with tempfile.TemporaryDirectory() as tmp:
        rec = Record()
        t0 = time.perf_counter()
        res = sphframe.run("bingham_slump", plugins=[rec], out=f"{tmp}/implicit",
                           output__writers=[], output__progress=False)
        implicit_wall = time.perf_counter() - t0
        s = res.summary
        case = res.case
        rh = case["rheology"]
        eta_max = rh["mu_p_Pa_s"] + rh["tau_y_Pa"] * rh["m_s"]
        h = case["particles"]["h_over_dx"] * s["dx_m"]
        dt_explicit = (case["steps"]["viscosity"]["dt_coefficient"] * h ** 2
                       * case["fluid"]["rho0_kg_m3"] / eta_max)
        t0 = time.perf_counter()
        ex = sphframe.run("bingham_slump", out=f"{tmp}/explicit", output__writers=[],
                          output__progress=False,
                          time__end_s=args.explicit_steps * dt_explicit,
                          output__interval_s=args.explicit_steps * dt_explicit,
                          steps__viscosity={**case["steps"]["viscosity"],
                                            "integration": "explicit"})
        explicit_wall = time.perf_counter() - t0
    cpu1 = cpu_times()
    steal = (100.0 * (cpu1[1] - cpu0[1]) / max(cpu1[0] - cpu0[0], 1)) if cpu0 and cpu1 else None
    es = ex.summary
    ms_per_step = 1e3 * es["stepping_s"] / es["steps"]
    explicit_steps_to_end = case["time"]["end_s"] / es["dt_s"]
    explicit_to_end = explicit_steps_to_end * ms_per_step / 1e3
    pos = res.particles.position[: res.particles.n_fluid]
    lo, hi = (np.array(case["fluid"]["blocks"][0][k]) for k in ("lo_m", "hi_m"))
    width, height = hi - lo
    k = rh["tau_y_Pa"] / (case["fluid"]["rho0_kg_m3"] * G)
    x_f = (3 * width * height / (2 * math.sqrt(2 * k))) ** (2 / 3)
    front = pos[:, 0].max() + s["dx_m"] / 2
    t = np.array(rec.t)
    fr = np.array(rec.front) + s["dx_m"] / 2
    last = t >= t[-1] - 0.5
    speed = (fr[last][-1] - fr[last][0]) / (t[last][-1] - t[last][0])
    out = {
        "threads": os.environ.get("NUMBA_NUM_THREADS", "all"), "cpu_steal_percent": steal,
        "fluid_particles": s["fluid_particles"], "dx_m": s["dx_m"], "end_s": s["t_end_s"],
        "implicit": {"wall_s": implicit_wall, "stepping_s": s["stepping_s"], "steps": s["steps"],
                     "mean_dt_s": s["t_end_s"] / s["steps"], "ms_per_step": 1e3 * s["stepping_s"] / s["steps"],
                     "viscous_iterations_mean": s["solver"]["viscosity.iterations"]["mean"],
                     "projection_iterations_mean": s["solver"]["pressure_projection.iterations"]["mean"]},
        "explicit": {"dt_s": es["dt_s"], "dt_limit_formula_s": dt_explicit,
                     "steps_run": es["steps"], "wall_s": explicit_wall,
                     "ms_per_step": ms_per_step, "steps_to_end": explicit_steps_to_end,
                     "extrapolated_wall_s": explicit_to_end},
        "speed_up": explicit_to_end / s["stepping_s"],
        "run_out_m": front, "plastic_run_out_m": x_f, "front_speed_last_0.5s_m_s": speed,
        "front_speed_over_sqrt_gH": speed / math.sqrt(G * height),
    }
    print(json.dumps(out, indent=1))
    path = ROOT / "bench" / "results" / "bingham_slump.json"
    path.write_text(json.dumps(out, indent=1) + "\n")

    fig = Figure(figsize=(10, 3.8))
    ax = fig.add_subplot(1, 2, 1)
    xs = np.linspace(0, x_f, 300)
    ax.fill_between([lo[0], hi[0]], [hi[1], hi[1]], color="0.9", label="initial column")
    ax.plot(pos[:, 0], pos[:, 1], ".", ms=1.5, color="tab:blue", label="sphframe, t = %g s" % s["t_end_s"])
    xc, top = surface(pos, s["dx_m"])
    ax.plot(xc, top, "-", color="tab:blue", lw=1)
    ax.plot(xs, np.sqrt(2 * k * (x_f - xs)), "k--", lw=1.2,
            label="plastic h dh/dx = tau_y/(rho g)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.set_xlim(0, 1.15 * x_f)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(f"run-out {front:.3f} m, plastic {x_f:.3f} m ({100 * (front / x_f - 1):+.1f} %)",
                 fontsize=9)
    ax = fig.add_subplot(1, 2, 2)
    ax.plot(t, fr, "-", color="tab:blue", label="front")
    ax.axhline(x_f, color="k", ls="--", lw=1, label="plastic run-out")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("front x [m]")
    ax.legend(fontsize=7)
    ax.set_title(f"front speed over the last 0.5 s: {speed:.1e} m/s", fontsize=9)
    fig.tight_layout()
    fig.savefig(ROOT / "docs" / "img" / "bingham_slump.png", dpi=130)
    print("wrote docs/img/bingham_slump.png, bench/results/bingham_slump.json")


if __name__ == "__main__":
    main()
