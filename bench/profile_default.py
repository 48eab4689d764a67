"""Where the default scheme's time step goes: milliseconds a step per operator and per part of
the pressure projection, in a case (the dam break unless ``--case``) between two times. Never
part of the tests.

    python bench/profile_default.py                       # dx = 0.01 m, t = 0.3 -> 0.5 s
    python bench/profile_default.py --dx 0.005 --from 0.2 --to 0.3
    python bench/profile_default.py --case wave_flume --dx 0.04 --from 3 --to 5

The run is taken to ``--from`` first (compiling and warming the code), then every step to
``--to`` is timed, with a wall-clock timer around each step operator and around the parts
named below (a Python-level wrapper: the parts nest, so the projection's parts add up to less
than its total and the correction's solve is inside the correction).
"""

from __future__ import annotations

import argparse
import collections
import time

import numba

from sphframe import neighbours
from sphframe.api import prepare

import sphframe_isph.projection as projection
import sphframe_isph.sbp as sbp

#: (object, attribute, label) of the parts that are timed, besides every step operator
PARTS = [
    (neighbours.NeighbourList, "build", "neighbour list build (when due)"),
    (neighbours.NeighbourList, "pairs", "pair geometry"),
    (projection, "free_surface_marks", "projection: free-surface marks"),
    (projection, "correction_matrices", "projection: correction matrices"),
    (projection.PressureProjection, "_boundary_map", "projection: wall pressure maps"),
    (projection, "_assemble_gradient_rows", "projection: assembly of B"),
    (projection.SurfaceCorrection, "__call__", "projection: surface correction"),
    (sbp, "solve_columns", "  correction: its column solve"),
    (projection.CoarseSpace, "build", "projection: coarse space"),
    (projection.NormalSolver, "rhs", "projection: right-hand side"),
    (projection.NormalSolver, "solve", "projection: conjugate gradients"),
]


def _timed(fn, label, totals):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[label] += time.perf_counter() - t0
    return wrapper


def _step_timer(fn, totals):
    def wrapper(self, *args):
        t0 = time.perf_counter()
        try:
            return fn(self, *args)
        finally:
            totals[f"step: {self.name}"] += time.perf_counter() - t0
    return wrapper


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="dam_break", help="a bundled case or a case file")
    ap.add_argument("--dx", type=float, default=0.01, help="particle spacing [m]")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a case override, as for sphframe run")
    ap.add_argument("--from", dest="t0", type=float, default=0.3, help="start timing at [s]")
    ap.add_argument("--to", dest="t1", type=float, default=0.5, help="stop at [s]")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    totals = collections.defaultdict(float)
    for obj, name, label in PARTS:
        setattr(obj, name, _timed(getattr(obj, name), label, totals))
    numba.set_num_threads(a.threads)
    from sphframe.case import parse_value

    over = {k: parse_value(v) for k, v in (kv.split("=", 1) for kv in a.set)}
    sim = prepare(a.case, {"dx": a.dx, "tf": a.t1, "threads": a.threads,
                           "output.writers": [], "output.progress": False, **over})
    for cls in {type(op) for op in sim.ops}:  # calls go through the class: label by name
        cls.__call__ = _step_timer(cls.__call__, totals)

    def advance():
        sim.advance(sim.next_dt(a.t1))
        sim._check()

    while sim.t < a.t0:
        advance()
    totals.clear()
    step0, t_start = sim.step, time.perf_counter()
    while sim.t < a.t1 - 1e-12:
        advance()
    n = sim.step - step0
    wall = time.perf_counter() - t_start
    pp = next(op for op in sim.ops if op.name == "pressure_projection")
    print(f"{a.case}, dx = {a.dx} m, {sim.particles.n} particles ({sim.particles.n_fluid} fluid), "
          f"{a.threads} threads: {n} steps from t = {a.t0} to {a.t1} s, "
          f"{1e3 * wall / n:.1f} ms a step; last step: CG {pp._last[0]} iterations, "
          f"correction {pp._last[2]}\n")
    print("| part | ms a step |\n|---|---|")
    for label, s in sorted(totals.items(), key=lambda kv: -kv[1]):
        print(f"| {label} | {1e3 * s / n:.2f} |")


if __name__ == "__main__":
    main()
