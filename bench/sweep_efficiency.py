"""A sweep's efficiency on this machine: ``sphframe.sweep`` on a local cluster, against the same
members run one after another in one process on all the cores. Never part of the tests.

    python bench/sweep_efficiency.py                  # 4 dam breaks, dx = 0.02 m, to 1 s
    python bench/sweep_efficiency.py --members 6 --tf 0.5

The members are the paper's dam break with four viscosities (1, 2, 5, 10 mPa s: about the same
cost each). Reports the sweep's wall time (cluster start to sweep.nc written), the sum of its
members' wall times (each member's task: set-up, stepping, files) and their ratio, the sweep's
efficiency (the members running side by side: at most the worker count); then the serial run
of the same members, each on every core (numba threads = cores), and the speed-up of the
sweep over it. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import sphframe

VISCOSITIES = [1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=4, choices=range(2, 7))
    ap.add_argument("--dx", type=float, default=0.02)
    ap.add_argument("--tf", type=float, default=1.0)
    args = ap.parse_args(argv)
    cores = len(os.sched_getaffinity(0))
    mus = VISCOSITIES[: args.members]
    over = {"particles.dx_m": args.dx, "time.end_s": args.tf, "output.writers": []}
    with tempfile.TemporaryDirectory() as tmp:
        # warm the compiled-code cache first, so that neither side pays for compiling
        sphframe.run("dam_break", out=str(Path(tmp) / "warm"), dx=args.dx, tf=0.02,
                     output__writers=[], output__progress=False)
        t0 = time.perf_counter()
        ds = sphframe.sweep("dam_break", {"rheology.mu_Pa_s": mus}, out=Path(tmp) / "sweep",
                            overrides=over, progress=False)
        sweep_s = time.perf_counter() - t0
        members_s = float(ds.attrs["members_wall_s"])
        threads = int(ds.threads.values.max())
        t0 = time.perf_counter()
        for mu in mus:
            sphframe.run("dam_break", out=str(Path(tmp) / f"serial_{mu:g}"), dx=args.dx,
                         tf=args.tf, threads=cores, output__writers=[],
                         output__progress=False, rheology__mu_Pa_s=mu)
        serial_s = time.perf_counter() - t0
    workers = min(len(mus), cores)   # the sweep's default: a worker per core
    print(f"{len(mus)} members (dam_break, dx = {args.dx:g} m, to {args.tf:g} s), {cores} cores")
    print()
    print("| | wall (s) |")
    print("|---|---|")
    print(f"| sweep, {workers} workers x {threads} thread(s) | {sweep_s:.1f} |")
    print(f"| its members' wall times, summed | {members_s:.1f} |")
    print(f"| **efficiency** (summed / sweep) | **{members_s / sweep_s:.2f}** |")
    print(f"| the same members one after another, {cores} threads each | {serial_s:.1f} |")
    print(f"| speed-up of the sweep over them | {serial_s / sweep_s:.2f} |")


if __name__ == "__main__":
    main()
