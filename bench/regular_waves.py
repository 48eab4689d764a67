"""Validation study: regular waves from the piston against linear theory (issue #11).

    python bench/regular_waves.py results/regular_waves      # a run of `sphframe run regular_waves`
    python bench/regular_waves.py --run --dx 0.02 --tf 20    # make the run first (into results/)

Prints, per gauge, the mean zero-crossing height once the ramped-in waves have arrived (the
ramp's end, the travel at the group velocity and one more period) and the mean level; the
celerity between neighbouring gauges, and by a phase fit over the gauges
(``sphframe.analysis.phase_celerity``); and the absorber's reflection coefficient by Goda &
Suzuki's two-gauge split over whole periods (a window of whole periods keeps the spectral
leakage out of the split) in front of the damping zone, with linear theory's wavenumber and
with the measured celerity's. Markdown tables, for docs/validation.md.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import xarray as xr

import sphframe
from sphframe import analysis as wa


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="?", default="results/regular_waves")
    ap.add_argument("--run", action="store_true", help="run the case into RESULTS first")
    ap.add_argument("--dx", type=float, default=None, help="with --run: particle spacing [m]")
    ap.add_argument("--tf", type=float, default=20.0, help="with --run: end time [s]")
    args = ap.parse_args(argv)
    if args.run:
        over = {"time__end_s": args.tf, "output__writers": [], "overwrite": True}
        if args.dx:
            over["particles__dx_m"] = args.dx
        res = sphframe.run("regular_waves", out=args.results, **over)
        print(f"run: {res.summary['steps']} steps in {res.summary['wall_s']:.1f} s")
    run = sphframe.open_run(args.results)
    case = run.case
    paddle = case["boundaries"]["paddle"]
    period, depth = paddle["period_s"], paddle["water_depth_m"]
    ramp = paddle["ramp_periods"] * period
    ds = run.gauges
    start = {g: ramp + float(ds.gauge_x.sel(gauge=g)) / wa.group_velocity(period, depth) + period
             for g in ds.gauge.values}
    rows = []
    for g in ds.gauge.values:
        e = ds.eta.sel(gauge=g).sel(time=slice(start[g], None))
        waves = wa.zero_crossing_waves(e - e.mean()) if e.time.size > 10 else None
        h = float(waves.height.mean()) if waves is not None and waves.height.size else np.nan
        rows.append((float(ds.gauge_x.sel(gauge=g)), h, 1000.0 * float(e.mean())))
    print(f"dx = {case['particles']['dx_m']} m, to {float(ds.time[-1]):g} s; target "
          f"H = {paddle['wave_height_m']} m, c = {wa.celerity(period, depth):.3f} m/s\n")
    print("| x [m] | " + " | ".join(f"{x:g}" for x, _, _ in rows) + " |")
    print("|---|" + "---|" * len(rows))
    print("| H [m] | " + " | ".join(f"{h:.4f}" for _, h, _ in rows) + " |")
    print("| mean level [mm] | " + " | ".join(f"{m:+.1f}" for _, _, m in rows) + " |")
    names = list(ds.gauge.values)
    cel = []
    for a, b in zip(names[:-1], names[1:]):
        ea = ds.eta.sel(gauge=a).sel(time=slice(start[b], None))
        eb = ds.eta.sel(gauge=b).sel(time=slice(start[b], None))
        d = float(ds.gauge_x.sel(gauge=b) - ds.gauge_x.sel(gauge=a))
        try:
            cel.append((a, b, wa.wave_celerity(ea, eb, d)))
        except ValueError:
            pass
    print("\ncelerity [m/s]: " + ", ".join(f"{a}-{b} {c:.3f}" for a, b, c in cel))
    c_sim = float(np.median([c for _, _, c in cel])) if cel else None
    if c_sim:
        print(f"median {c_sim:.3f} m/s, {100 * (c_sim / wa.celerity(period, depth) - 1):+.1f} % "
              "against linear theory")
    zone = case.get("steps", {}).get("damping_zone", {}).get("x_start_m")
    front = [g for g in names if zone is None or float(ds.gauge_x.sel(gauge=g)) < zone]
    # the phase fit over one common window: the gauges from 2 m to 2 m short of the
    # absorber, from the latest of their starts, over up to four whole periods
    fit = [g for g in front if 2.0 <= float(ds.gauge_x.sel(gauge=g))
           and (zone is None or float(ds.gauge_x.sel(gauge=g)) <= zone - 2.0)]
    for m in range(len(fit), 1, -1):  # a short record: the nearer gauges only
        t_fit = max(start[g] for g in fit[:m])
        n_fit = min(4, int((float(ds.time[-1]) - t_fit) // period))
        if n_fit >= 2:
            e = ds.eta.sel(gauge=fit[:m]).sel(time=slice(t_fit, t_fit + n_fit * period))
            c_fit = wa.phase_celerity(e, period)
            print(f"phase fit over {fit[0]}-{fit[m - 1]}, {n_fit} periods from {t_fit:.2f} s: "
                  f"{c_fit:.3f} m/s, "
                  f"{100 * (c_fit / wa.celerity(period, depth) - 1):+.1f} % against linear theory")
            break
    pairs = [(a, b) for a, b in zip(front[:-1], front[1:])][-3:]
    pairs += [(a, b) for a, b in zip(front[:-2], front[2:])][-2:]
    t0 = max(start[b] for _, b in pairs) if pairs else 0.0
    n = int((float(ds.time[-1]) - t0) // period)
    if n < 2 or not pairs:
        print("\nreflection: the record holds under two whole periods after the waves "
              "arrive in front of the absorber; run longer (--tf)")
        return 0
    window = slice(t0, t0 + n * period - 0.5 * float(ds.time[1] - ds.time[0]))
    print(f"\nreflection coefficient, Goda & Suzuki over {n} whole periods from {t0:.2f} s "
          "(linear k; measured celerity):")
    for a, b in pairs:
        sp = float(ds.gauge_x.sel(gauge=b) - ds.gauge_x.sel(gauge=a))
        ea, eb = ds.eta.sel(gauge=a).sel(time=window), ds.eta.sel(gauge=b).sel(time=window)
        kr = [wa.incident_reflected(ea, eb, sp, depth, celerity_m_s=c)
              .attrs["reflection_coefficient"] for c in (None, c_sim)]
        print(f"  {a}-{b} ({sp:g} m): {kr[0]:.3f}; {kr[1]:.3f}")
    run.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
