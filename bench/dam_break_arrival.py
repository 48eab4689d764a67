"""How the dam break's arrival at the far wall depends on the pressure solve: t sqrt(g/H) when
the farthest fluid particle (plus dx/2) first reaches x = 3.22 m, for each preconditioner and
tolerance of the projection's conjugate gradients. Never part of the tests.

    python bench/dam_break_arrival.py [--dx 0.02] [--tf 0.9] [--rtol 1e-4 1e-5 1e-6 1e-8]
"""

from __future__ import annotations

import argparse
import math
import tempfile

import sphframe
from front import Front

L_M, H_M, G = 3.22, 0.6, 9.81


def arrival(dx, tf, cell, rtol):
    front = Front()
    with tempfile.TemporaryDirectory() as tmp:
        res = sphframe.run("dam_break", plugins=[front], dx=dx, tf=tf, out=tmp + "/out",
                           output__writers=[], output__progress=False,
                           steps__pressure_projection={"coarse_cell_over_dx": cell,
                                                       "rtol": rtol})
    hit = front.reaches(L_M)
    its = res.summary["solver"]["pressure_projection.iterations"]["mean"]
    return hit * math.sqrt(G / H_M), res.summary["steps"], its


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.02)
    ap.add_argument("--tf", type=float, default=0.9)
    ap.add_argument("--rtol", type=float, nargs="*", default=[1e-4, 1e-5, 1e-6, 1e-8])
    args = ap.parse_args()
    print("| rtol | preconditioner | arrival t sqrt(g/H) | steps | CG iterations a step |")
    print("|---|---|---|---|---|")
    for rtol in args.rtol:
        for name, cell in (("Jacobi", 0.0), ("two-level", 4.0)):
            a, n, its = arrival(args.dx, args.tf, cell, rtol)
            print(f"| {rtol:g} | {name} | {a:.3f} | {n} | {its:.1f} |", flush=True)


if __name__ == "__main__":
    main()
