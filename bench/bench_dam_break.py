"""Throughput benchmark: the paper's dam break with the paper's scheme (explicit pressure,
fixed dt) at several resolutions and thread counts.

Each configuration runs in its own process (so peak memory and numba state are its own):
``steps`` time steps with output off; the time step scales with dx (dt = 0.02 dx s/m, i.e.
4e-4 s at dx = 0.02 m). Reported per configuration: particles, particle-steps per second of the
stepping loop without the first step, the first step (numba compile or cache load), peak memory.
Compile time is measured once with an empty numba cache.

    python bench/bench_dam_break.py                  # full table (dx = 0.02, 0.01, 0.005)
    python bench/bench_dam_break.py --dx 0.02 --steps 100 --threads 1

Writes bench/results/dam_break.json and docs/img/dam_break_psps.png; prints a Markdown
table for docs/performance.md. Never part of the test run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

CHILD = r"""
import json, resource, sys, time
import sphframe
dx, steps, threads, tf = float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
over = dict(dx=dx, dt=0.02 * dx, threads=threads, out=sys.argv[5], output__writers=[],
            output__progress=False, output__log_every=10**6)
if steps > 0:
    over["run__max_steps"] = steps
else:
    over["tf"] = tf
t0 = time.perf_counter()
res = sphframe.run("dam_break_paper", **over)
s = res.summary
s["process_s"] = time.perf_counter() - t0
s["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
print("RESULT " + json.dumps(s))
"""


def cpu_times():
    """(steal, total) jiffies of all CPUs from /proc/stat (steal: time the hypervisor gave
    this virtual machine's CPUs to others)."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except OSError:
        return 0, 0
    return (v[7] if len(v) > 7 else 0), sum(v[:8])


def run_child(dx, steps, threads, tf=0.0, cache_dir=None, repeat=1):
    env = dict(os.environ)
    if cache_dir:
        env["NUMBA_CACHE_DIR"] = cache_dir
    best = None
    for _ in range(repeat):
        st0, tot0 = cpu_times()
        with tempfile.TemporaryDirectory() as out:
            r = subprocess.run([sys.executable, "-c", CHILD, str(dx), str(steps), str(threads),
                                str(tf), out], capture_output=True, text=True, env=env)
        st1, tot1 = cpu_times()
        line = [l for l in r.stdout.splitlines() if l.startswith("RESULT ")]
        if r.returncode != 0 or not line:
            raise SystemExit(f"benchmark child failed:\n{r.stderr[-2000:]}")
        s = json.loads(line[0][7:])
        s["steal_pct"] = 100.0 * (st1 - st0) / max(tot1 - tot0, 1)
        if best is None or s["particle_steps_per_s"] > best["particle_steps_per_s"]:
            best = s
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=float, nargs="*", default=[0.02, 0.01, 0.005])
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--steps", type=int, default=300, help="time steps per throughput run")
    ap.add_argument("--repeat", type=int, default=3, help="best of N (the machine is shared)")
    ap.add_argument("--solution-dx", type=float, nargs="*", default=[0.02, 0.01],
                    help="resolutions for the time-to-solution run to t = 1.6 s (2 threads)")
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory() as cache:
        cold = run_child(args.dx[0], 2, max(args.threads), cache_dir=cache)
    rows = []
    for dx in args.dx:
        for th in args.threads:
            s = run_child(dx, args.steps, th, repeat=args.repeat)
            rows.append({"dx_m": dx, "threads": th, "particles": s["particles"],
                         "fluid_particles": s["fluid_particles"], "steps": s["steps"],
                         "psps": s["particle_steps_per_s"], "first_step_s": s["first_step_s"],
                         "peak_rss_mb": s["peak_rss_mb"], "steal_pct": s["steal_pct"]})
            print(f"dx={dx} threads={th}: {rows[-1]['psps'] / 1e6:.2f} M particle-steps/s "
                  f"(CPU steal {s['steal_pct']:.0f} %)", file=sys.stderr)
    solutions = []
    for dx in args.solution_dx:
        s = run_child(dx, 0, 2, tf=1.6)
        solutions.append({"dx_m": dx, "particles": s["particles"], "steps": s["steps"],
                          "wall_s": s["wall_s"], "stepping_s": s["stepping_s"],
                          "psps": s["particle_steps_per_s"], "peak_rss_mb": s["peak_rss_mb"],
                          "steal_pct": s["steal_pct"]})
    out = {"compile_s": cold["first_step_s"], "throughput": rows, "time_to_solution": solutions,
           "command": "python bench/bench_dam_break.py " + " ".join(argv or sys.argv[1:])}
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "dam_break.json").write_text(json.dumps(out, indent=2) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for th in args.threads:
        r = [x for x in rows if x["threads"] == th]
        ax.plot([x["particles"] for x in r], [x["psps"] / 1e6 for x in r], "o-", label=f"{th} thread(s)")
    ax.set_xscale("log")
    ax.set_xlabel("particles")
    ax.set_ylabel("M particle-steps / s")
    ax.set_title("sphframe explicit ISPH, dam break")
    ax.legend()
    fig.tight_layout()
    fig.savefig(HERE.parent / "docs" / "img" / "dam_break_psps.png", dpi=120)

    print(f"numba compile (empty cache, first step): {cold['first_step_s']:.1f} s\n")
    print("| dx (m) | particles (fluid) | threads | M particle-steps/s | first step (s, cached) | peak RSS (MB) | CPU steal (%) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['dx_m']} | {r['particles']} ({r['fluid_particles']}) | {r['threads']} | "
              f"{r['psps'] / 1e6:.2f} | {r['first_step_s']:.2f} | {r['peak_rss_mb']:.0f} | "
              f"{r['steal_pct']:.0f} |")
    print("\n| dx (m) | particles | steps to 1.6 s | wall (s) | stepping (s) | M particle-steps/s | peak RSS (MB) | CPU steal (%) |")
    print("|---|---|---|---|---|---|---|---|")
    for s in solutions:
        print(f"| {s['dx_m']} | {s['particles']} | {s['steps']} | {s['wall_s']:.1f} | "
              f"{s['stepping_s']:.1f} | {s['psps'] / 1e6:.2f} | {s['peak_rss_mb']:.0f} | "
              f"{s['steal_pct']:.0f} |")


if __name__ == "__main__":
    main()
