"""A period scan from one sweep.nc: the bundled regular waves (H = 0.05 m, h = 0.64 m) at
several periods, each member's wave height and celerity against linear theory.

    sphframe sweep regular_waves --vary boundaries.paddle.period_s=1.0,1.5,2.0 \\
        --set time.end_s=14.0 --set output.writers=[] --out results/sweep_wave_periods
    python docs/examples/sweep_wave_periods.py results/sweep_wave_periods \\
        -o docs/img/sweep_wave_periods.png

Per member, over up to four periods once the ramped-in waves are at full height at the farthest
gauge used (the ramp, the travel at the group velocity, a period): the mean zero-crossing
height at x = 2-5 m against the target (the piston's stroke comes from Biesel's transfer),
and the phase celerity along those gauges (sphframe.analysis.phase_celerity, unwrapped about
linear theory's: at T = 1.0 s the gauges are 0.66 wavelengths apart) against the dispersion
relation. Prints a Markdown table and draws eta(t) at x = 4 m per period.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib
import numpy as np
import xarray as xr

from sphframe import analysis as wa

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

KEY = "boundaries.paddle.period_s"
GAUGES = ["x2", "x3", "x4", "x5"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", help="the sweep's folder (it holds sweep.nc)")
    ap.add_argument("-o", "--output", required=True, help="PNG to write")
    args = ap.parse_args(argv)

    ds = xr.open_dataset(Path(args.sweep) / "sweep.nc")
    depth = float(ds.paddle_x.attrs.get("water_depth_m", 0.64))
    target = 0.05
    fig, ax = plt.subplots(figsize=(7.0, 3.8))
    print("| T (s) | L (m) | H at 2-5 m (m) | vs target | c (m/s) | linear c (m/s) | error | "
          "member wall (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for T in ds[KEY].values:
        member = ds.sel({KEY: T})
        if member.status.item() != "completed":
            print(f"| {T:g} | | {member.status.item()}: {member.error.item()} | | | | | |")
            continue
        eta = member.eta.sel(gauge=GAUGES)
        far = float(eta.gauge_x.max())
        t0 = 2 * T + far / wa.group_velocity(T, depth) + T   # ramp_periods = 2
        window = eta.sel(time=slice(t0, min(t0 + 4 * T, float(eta.time.max()))))
        heights = [float(wa.zero_crossing_waves(w - w.mean()).height.mean())
                   for w in (window.sel(gauge=g) for g in GAUGES)]
        c_lin = wa.celerity(float(T), depth)
        c = wa.phase_celerity(window, float(T), guess_m_s=c_lin)
        H = float(np.mean(heights))
        print(f"| {T:g} | {wa.wavelength(float(T), depth):.2f} | {H:.4f} | "
              f"{100 * (H / target - 1):+.1f} % | {c:.3f} | {c_lin:.3f} | "
              f"{100 * (c / c_lin - 1):+.1f} % | {float(member.wall_s):.0f} |")
        x4 = member.eta.sel(gauge="x4")
        ax.plot(x4.time, x4, lw=1.0, label=f"T = {T:g} s: H {100 * (H / target - 1):+.1f} %, "
                                           f"c {100 * (c / c_lin - 1):+.1f} %")
    ax.axhline(target / 2, color="k", lw=0.6, ls=":")
    ax.axhline(-target / 2, color="k", lw=0.6, ls=":", label="target crest and trough")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\eta$ at x = 4 m (m)")
    ax.set_title("Regular waves, a period scan (one sweep, sweep.nc)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)


if __name__ == "__main__":
    main()
