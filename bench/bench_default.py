"""Benchmarks of the default scheme (implicit projection, adaptive dt). Never part of the tests.

    python bench/bench_default.py scaling [--steps 30] [--scheme projection] [--coarse-cell-over-dx 4]
    python bench/bench_default.py coldstart               # empty numba cache -> first step:
                                                          # alone, with its helper, after
                                                          # `sphframe warmup`; then warm;
                                                          # compile time per dispatcher
    python bench/bench_default.py shared [--steps 1000]   # threads with another busy process
    python bench/bench_default.py solution [--dx 0.01]    # dam break to 1.5 s, time to solution
    python bench/bench_default.py preconditioner [--dx 0.01] [--tf 0.5] [--repeat 2]
                                                  # Jacobi against two-level, alternating runs

Each measurement runs in its own process. ``scaling`` runs the first ``--steps`` steps of the dam
break (after a 10-step warm-up that loads the compiled code) at spacings from 0.04 to 0.004 m
(about 2 k to 100 k particles) and fits time per step ~ N^p. ``shared`` starts one busy Python
process per spare core, then times 1 000 steps of the paper's explicit dam break (dx = 0.02 m)
with the default thread setting and with ``--threads 1``. Every result prints the CPU steal of
its run (a shared virtual machine: a run with steal is not comparable). Results go to
bench/results/*.json, the scaling plot to docs/img/scaling.png.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"

CHILD = r"""
import json, resource, sys, time
from numba.core import event
compile_s, stack = {}, []
class Compiles(event.Listener):  # each dispatcher's own compile time, its callees' taken out
    def on_start(self, e):
        stack.append([time.perf_counter(), 0.0])
    def on_end(self, e):
        f = e.data["dispatcher"].py_func
        start, callees = stack.pop()
        took = time.perf_counter() - start
        name = f.__module__ + "." + f.__qualname__
        compile_s[name] = compile_s.get(name, 0.0) + took - callees
        if stack:
            stack[-1][1] += took
event.register("numba:compile", Compiles())
t0 = time.perf_counter()
import sphframe
over = json.loads(sys.argv[1])
warm = over.pop("_warmup_steps", 0)
sim = sphframe.prepare("dam_break", over)
t_setup = time.perf_counter() - t0
for _ in range(warm):
    sim.advance(sim.next_dt(1e9))
    sim._check()
s = sim.run()
s["import_and_setup_s"] = t_setup
s["process_s"] = time.perf_counter() - t0
s["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
s["compile_s"] = {"dispatchers": len(compile_s), "total": sum(compile_s.values()),
                  "largest": sorted(compile_s.items(), key=lambda kv: -kv[1])[:8]}
print("RESULT " + json.dumps(s))
"""


def cpu_times():
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    return v[7], sum(v[:8])


def child(over: dict, env=None) -> dict:
    s0, t0 = cpu_times()
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(over)], capture_output=True,
                         text=True, env=env or dict(os.environ))
    s1, t1 = cpu_times()
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
    if not line:
        raise SystemExit(f"child failed:\n{out.stderr[-3000:]}")
    res = json.loads(line[0][7:])
    res["cpu_steal_pct"] = 100.0 * (s1 - s0) / max(t1 - t0, 1)
    return res


def base(tmp, **extra):
    return {"output.writers": [], "output.progress": False, "output.log_every": 10 ** 6,
            "output.dir": str(Path(tmp) / "out"), **extra}


def scaling(args):
    import numpy as np
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for dx in args.dx or [0.04, 0.02, 0.01, 0.007, 0.005, 0.004]:
            extra = ({"steps.pressure_projection.coarse_cell_over_dx": args.coarse_cell_over_dx}
                     if args.coarse_cell_over_dx is not None else {})
            r = child(base(tmp, **{"particles.dx_m": dx, "run.max_steps": args.steps + 10,
                                   "time.end_s": 10.0, "_warmup_steps": 0,
                                   "scheme.name": args.scheme, **extra}))
            per_step = (r["stepping_s"] - r["first_step_s"]) / (r["steps"] - 1)
            it = r["solver"]["pressure_projection.iterations"]["mean"]
            sbp = r["solver"].get("pressure_projection.sbp_iterations", {"mean": 0.0})["mean"]
            rows.append({"dx_m": dx, "particles": r["particles"], "steps": r["steps"],
                         "s_per_step": per_step, "iterations_mean": it,
                         "correction_iterations_mean": sbp,
                         "ms_per_iteration": 1e3 * per_step / max(it, 1),
                         "peak_rss_mb": r["peak_rss_mb"],
                         "cpu_steal_pct": r["cpu_steal_pct"]})
            print(f"dx {dx}: {r['particles']} particles, {1e3 * per_step:.1f} ms/step, "
                  f"{it:.0f} projection and {sbp:.0f} correction iterations, "
                  f"peak RSS {r['peak_rss_mb']:.0f} MB, "
                  f"steal {r['cpu_steal_pct']:.0f} %", flush=True)
    n = np.array([r["particles"] for r in rows], float)
    t = np.array([r["s_per_step"] for r in rows])
    k = np.array([r["iterations_mean"] for r in rows])
    p = np.polyfit(np.log(n), np.log(t), 1)[0]
    q = np.polyfit(np.log(n), np.log(k), 1)[0]
    print(f"time per step ~ N^{p:.2f}, iterations ~ N^{q:.2f}")
    tag = "" if args.coarse_cell_over_dx is None else f"_coarse{args.coarse_cell_over_dx:g}"
    save(("scaling" if args.scheme == "default" else f"scaling_{args.scheme}") + tag,
         {"scheme": args.scheme, "rows": rows, "time_exponent": p, "iteration_exponent": q})
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    ax[0].loglog(n, 1e3 * t, "o-", label=f"measured, ~N^{p:.2f}")
    ax[0].loglog(n, 1e3 * t[0] * (n / n[0]) ** 1.1, "k--", lw=0.8, label="N^1.1 (target)")
    ax[0].set_xlabel("particles")
    ax[0].set_ylabel("time per step [ms]")
    ax[0].legend()
    ax[1].semilogx(n, k, "s-", label="projection")
    ax[1].semilogx(n, [r["correction_iterations_mean"] for r in rows], "^-",
                   label="surface correction")
    ax[1].set_xlabel("particles")
    ax[1].set_ylabel("iterations per step")
    ax[1].legend()
    solver = ("" if args.coarse_cell_over_dx is None
              else ", Jacobi CG" if args.coarse_cell_over_dx == 0
              else f", two-level CG (coarse cells {args.coarse_cell_over_dx:g} dx)")
    fig.suptitle(f"{args.scheme} scheme{solver}, dam break, first {args.steps} steps, 2 threads")
    fig.tight_layout()
    name = ("scaling" if args.scheme == "default" else f"scaling_{args.scheme}") + tag + ".png"
    fig.savefig(HERE.parent / "docs" / "img" / name, dpi=110)


def coldstart(args):
    """Empty numba cache -> the end of the first step, three ways: the run alone
    (SPHFRAME_COMPILE_HELPER=0), the run with its helper process (the default), and
    `sphframe warmup` first; then a warm cache."""
    out = {}
    for label in ("cold_alone", "cold_with_helper", "after_warmup", "warm"):
        with tempfile.TemporaryDirectory() as tmp:
            cache = Path(tmp) / "numba_cache"
            env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
            if label == "cold_alone":
                env["SPHFRAME_COMPILE_HELPER"] = "0"
            warm_s = None
            if label in ("after_warmup", "warm"):
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "sphframe.cli", "warmup"], env=env,
                               check=True, capture_output=True)
                warm_s = time.perf_counter() - t0
            if label == "warm":  # a run that loads everything, after one that did
                child(base(tmp, **{"run.max_steps": 1, "particles.dx_m": 0.01}), env)
            t0 = time.perf_counter()
            r = child(base(tmp, **{"run.max_steps": 1, "particles.dx_m": 0.01}), env)
            out[label] = {"import_and_setup_s": r["import_and_setup_s"],
                          "first_step_s": r["first_step_s"], "process_s": r["process_s"],
                          "wall_s": time.perf_counter() - t0, "warmup_s": warm_s,
                          "cpu_steal_pct": r["cpu_steal_pct"], "compile_s": r["compile_s"]}
            print(label, out[label], flush=True)
    save("coldstart", out)


def shared(args):
    spare = max(1, (os.cpu_count() or 2) - 1)
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(spare)]
    try:
        time.sleep(1.0)
        out = {}
        with tempfile.TemporaryDirectory() as tmp:
            for label, threads in (("default", 0), ("threads=1", 1), ("threads=2", 2)):
                over = base(tmp, **{"scheme.name": "paper", "time.step": "fixed",
                                    "time.dt_s": 4e-4, "run.max_steps": args.steps,
                                    "time.end_s": 100.0, "run.threads": threads})
                r = child(over)
                out[label] = {"stepping_s": r["stepping_s"], "threads": r["threads"],
                              "cpu_steal_pct": r["cpu_steal_pct"]}
                print(label, out[label], flush=True)
    finally:
        for b in busy:
            b.kill()
    save("shared", out)


def solution(args):
    with tempfile.TemporaryDirectory() as tmp:
        r = child(base(tmp, **{"particles.dx_m": args.dx, "time.end_s": args.tf}))
    keep = {k: r[k] for k in ("particles", "steps", "setup_s", "first_step_s", "stepping_s",
                              "wall_s", "process_s", "peak_rss_mb", "cpu_steal_pct", "solver",
                              "threads")}
    print(json.dumps(keep, indent=1))
    save(f"solution_dx{args.dx:g}", keep)


def preconditioner(args):
    """The projection's CG with Jacobi alone (coarse_cell_over_dx = 0) and with the two-level
    preconditioner (4 dx), runs alternating so that a machine that changes speed hits both."""
    rows = []
    for rep in range(args.repeat):
        for cell in (0.0, 4.0):
            with tempfile.TemporaryDirectory() as tmp:
                r = child(base(tmp, **{"particles.dx_m": args.dx, "time.end_s": args.tf,
                                       "_warmup_steps": 10,
                                       "steps.pressure_projection.coarse_cell_over_dx": cell}))
            it = r["solver"]["pressure_projection.iterations"]["mean"]
            rows.append({"coarse_cell_over_dx": cell, "steps": r["steps"],
                         "stepping_s": r["stepping_s"], "iterations_mean": it,
                         "cpu_steal_pct": r["cpu_steal_pct"]})
            print(f"coarse_cell_over_dx {cell:3.0f}: {r['steps']} steps, {r['stepping_s']:.1f} s "
                  f"stepping, {it:.1f} CG iterations a step, steal {r['cpu_steal_pct']:.0f} %",
                  flush=True)
    save(f"preconditioner_dx{args.dx:g}", rows)


def save(name, data):
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{name}.json").write_text(json.dumps(data, indent=1))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("scaling")
    s.add_argument("--steps", type=int, default=30)
    s.add_argument("--dx", type=float, nargs="*")
    s.add_argument("--scheme", default="default", help="a registered scheme name")
    s.add_argument("--coarse-cell-over-dx", type=float, default=None,
                   help="steps.pressure_projection.coarse_cell_over_dx (4: two-level CG)")
    sub.add_parser("coldstart")
    s = sub.add_parser("shared")
    s.add_argument("--steps", type=int, default=1000)
    s = sub.add_parser("solution")
    s.add_argument("--dx", type=float, default=0.01)
    s.add_argument("--tf", type=float, default=1.5)
    s = sub.add_parser("preconditioner")
    s.add_argument("--dx", type=float, default=0.01)
    s.add_argument("--tf", type=float, default=0.5)
    s.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    {"scaling": scaling, "coldstart": coldstart, "shared": shared, "solution": solution,
     "preconditioner": preconditioner}[args.cmd](args)


if __name__ == "__main__":
    main()
