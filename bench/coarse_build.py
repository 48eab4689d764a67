"""Time of the coarse space's set-up (envelope, assembly, factorisation: ``CoarseSpace.build``)
on the pressure system of the default scheme's dam break, taken from a run at ``--at``. Never
part of the tests.

    python bench/coarse_build.py                     # dx = 0.01 m, the system at t = 0.3 s
    python bench/coarse_build.py --dx 0.005 --at 0.1 --threads 1

The run is advanced to ``--at``; the matrix B, the row weights, the mask and the groups of the
next projection are copied, and ``build`` is called ``--repeat`` times on them (the first call
loads or compiles the kernels and is not counted). Prints the median and the fastest call.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

import sphframe.linalg as linalg
from sphframe.api import prepare
from sphframe.coarse import CoarseSpace


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.01, help="particle spacing [m]")
    ap.add_argument("--at", type=float, default=0.3, help="take the system at this time [s]")
    ap.add_argument("--repeat", type=int, default=300)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    numba.set_num_threads(a.threads)
    seen = {}
    solve = linalg.NormalSolver.solve

    def capture(self, B, weight, c, x, mask, rtol, max_iter, coarse=None):
        if coarse is not None:
            seen.update(B=B, weight=weight.copy(), mask=mask.copy(), groups=coarse.groups.copy(),
                        ng=coarse.ng)
        return solve(self, B, weight, c, x, mask, rtol, max_iter, coarse)

    linalg.NormalSolver.solve = capture
    sim = prepare("dam_break", {"dx": a.dx, "tf": a.at + 1.0, "output.writers": [],
                                "output.progress": False})
    while sim.t < a.at:
        sim.advance(sim.next_dt(a.at + 1.0))
    linalg.NormalSolver.solve = solve
    B, ng = seen["B"], seen["ng"]
    work = CoarseSpace(B.nc)
    work.groups[:] = seen["groups"]
    work.build(B, seen["weight"], seen["mask"], ng)
    took = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        work.build(B, seen["weight"], seen["mask"], ng)
        took.append(time.perf_counter() - t0)
    print(f"dam break, dx = {a.dx} m, t = {sim.t:.3f} s, {a.threads} threads: {B.nc} unknowns, "
          f"{ng} groups, envelope {work.env_ptr[ng]} entries, {B.indptr[-1]} entries of B; "
          f"build {1e3 * np.median(took):.2f} ms median, {1e3 * min(took):.2f} ms fastest")


if __name__ == "__main__":
    main()
