"""Validation study: what the surface correction's iteration cap buys, per cap.

For each value of ``steps.pressure_projection.surface_correction_max_iterations`` it runs, with
the default scheme at dx = 0.02 m: the Martin & Moyce collapse (mean relative error of the front
against the experiment, bench/martin_moyce_resolution.py's measure) and the dam break to 3 s
(steps, stepping time, the largest E/E0, E/E0 at 1.5 s, the arrival t sqrt(g/H) at the far wall
as tests/test_validation.py measures it, the safeguard's corrections and its deepest one, and
the correction's mean relative residual from summary.json). Prints a Markdown table.

    python bench/correction_cap.py                 # caps 10, 15, 30
    python bench/correction_cap.py --caps 15 --dx 0.01

Never part of the test run.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import sphframe  # noqa: E402
from dam_break_arrival import H_M, L_M  # noqa: E402
from front import Front  # noqa: E402
from martin_moyce_resolution import A_M, END_S, G, mean_relative_error  # noqa: E402

KEY = "steps__pressure_projection__surface_correction_max_iterations"


def martin_moyce(dx, cap):
    rec = Front()
    with tempfile.TemporaryDirectory() as out:
        sphframe.run("martin_moyce", plugins=[rec], dx=dx, tf=END_S, out=out,
                     output__writers=[], output__progress=False, **{KEY: cap})
    T = np.array([0.0] + rec.t) * np.sqrt(2 * G / A_M)
    Z = np.array([A_M] + rec.x) / A_M
    return mean_relative_error(T, Z)[0]


def dam_break(dx, cap):
    rec = Front()
    with tempfile.TemporaryDirectory() as out:
        res = sphframe.run("dam_break", plugins=[rec], dx=dx, tf=3.0, out=out,
                           output__writers=[], output__progress=False, **{KEY: cap})
    s, e = res.summary, res.summary["energy"]
    return {"status": s["status"], "steps": s["steps"], "stepping_s": s["stepping_s"],
            "max_E": e["max_E_over_E0"], "E_1.5": float(np.interp(1.5, e["t_s"], e["E_over_E0"])),
            "arrival": rec.reaches(L_M) * np.sqrt(G / H_M),
            "corrections": s["wall_corrections"],
            "deepest_dx": s["boundaries"]["tank"]["deepest_penetration_over_dx"],
            "residual": s["solver"]["pressure_projection.sbp_residual"]["mean"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--caps", type=int, nargs="+", default=[10, 15, 30])
    ap.add_argument("--dx", type=float, default=0.02)
    a = ap.parse_args(argv)
    print(f"dx = {a.dx} m\n")
    print("| cap | Martin & Moyce error | dam break: steps | stepping (s) | max E/E0 | E/E0 at 1.5 s "
          "| arrival t√(g/H) | safeguard corrections (deepest) | correction residual, mean |")
    print("|---|---|---|---|---|---|---|---|---|")
    for cap in a.caps:
        err = martin_moyce(a.dx, cap)
        d = dam_break(a.dx, cap)
        print(f"| {cap} | {100 * err:.2f} % | {d['steps']} ({d['status']}) | {d['stepping_s']:.1f} "
              f"| {d['max_E']:.4f} | {d['E_1.5']:.3f} | {d['arrival']:.3f} "
              f"| {d['corrections']} ({d['deepest_dx']:.2f} dx) | {100 * d['residual']:.2f} % |",
              flush=True)


if __name__ == "__main__":
    main()
