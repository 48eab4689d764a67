"""Validation plot: the dam break's far-wall pressure at y = 0.2 H against Buchner (2002).

    sphframe run dam_break --tf 1.4 --out results/dam_break_0.02
    sphframe run dam_break --tf 1.4 --dx 0.01 --out results/dam_break_0.01
    python bench/dam_break_wall_pressure.py results/dam_break_0.02 results/dam_break_0.01 \\
        -o docs/img/dam_break_wall_pressure.png

Reads each run's ``gauges.nc`` (the case's probe ``buchner`` at (3.22 m, 0.12 m)) and draws
p/(rho g H) against t sqrt(g/H) with the experiment's points; prints the onset (the first
sample at or above 0.1 rho g H) and the range over 3.5 < t* < 5 of each run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import sphframe

REFERENCE = Path(__file__).resolve().parents[1] / "tests" / "data" / \
    "buchner_2002_wall_pressure_y0.2H.csv"
G, H, RHO = 9.81, 0.6, 1000.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="results folders of the dam_break case")
    ap.add_argument("-o", "--output", default=None, help="PNG to write")
    args = ap.parse_args(argv)
    ref = np.loadtxt(REFERENCE, delimiter=",", comments="#")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4), constrained_layout=True)
    ax.plot(ref[:, 0], ref[:, 1], "ko", ms=3, label="Buchner (2002), experiment")
    for folder in args.runs:
        with sphframe.open_run(folder) as run:
            dx = run.case["particles"]["dx_m"]
            ds = run.gauges
            t = ds.time.values * np.sqrt(G / H)
            p = ds.pressure.sel(probe="buchner").values / (RHO * G * H)
        wet = np.flatnonzero(np.nan_to_num(p) >= 0.1)
        late = (t > 3.5) & (t < 5.0)
        onset = t[wet[0]] if wet.size else float("nan")
        print(f"{folder}: dx = {dx} m, onset t* = {onset:.2f}, 3.5 < t* < 5: "
              f"{np.nanmin(p[late]):.2f} to {np.nanmax(p[late]):.2f} "
              f"(mean {np.nanmean(p[late]):.2f})")
        ax.plot(t, p, lw=1, label=f"sphframe, dx = {dx} m")
    ax.axvspan(3.5, 5.0, color="0.9", zorder=0)
    ax.set_xlim(0, 6.5)
    ax.set_ylim(-0.5, 1.5)
    ax.set_xlabel("t sqrt(g/H)")
    ax.set_ylabel("p / (rho g H) at x = 3.22 m, y = 0.2 H")
    ax.legend(loc="upper left")
    if args.output:
        fig.savefig(args.output, dpi=150)
        print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
