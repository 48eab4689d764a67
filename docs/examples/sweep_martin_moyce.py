"""A resolution study from one sweep.nc: the Martin & Moyce (1952) surge front at three
particle spacings, against the experiment.

    sphframe sweep martin_moyce --vary particles.dx_m=0.02,0.01,0.005 \\
        --set time.end_s=0.34 --set output.writers=[] --out results/sweep_martin_moyce
    python docs/examples/sweep_martin_moyce.py results/sweep_martin_moyce \\
        -o docs/img/sweep_martin_moyce.png

Everything comes from the sweep's gathered record (xarray): the front gauge ``front_x``
(time, particles.dx_m), and summary.json's ``wall_s`` and ``fluid_particles`` per member. Prints
a Markdown table of the mean relative error of Z(T) over Martin & Moyce's points with
0.5 <= T <= 2.5 (T = t sqrt(2g/a), Z = x_front / a, a = 0.3 m).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib
import numpy as np
import xarray as xr

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "tests" / "data" / "martin_moyce_1952_n2_a2.25in.csv"
A_M, G = 0.3, 9.81      # the case's column width [m], gravity [m/s^2]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", help="the sweep's folder (it holds sweep.nc)")
    ap.add_argument("-o", "--output", required=True, help="PNG to write")
    args = ap.parse_args(argv)

    ds = xr.open_dataset(Path(args.sweep) / "sweep.nc")
    ref = np.loadtxt(REFERENCE, delimiter=",", comments="#")
    window = ref[(ref[:, 0] >= 0.5) & (ref[:, 0] <= 2.5)]
    T = ds.time * np.sqrt(2 * G / A_M)
    Z = ds.front_x.sel(front="front") / A_M

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    print("| dx (m) | fluid particles | Z at T = 1.0, 2.0 | mean relative error | wall (s) |")
    print("|---|---|---|---|---|")
    for dx in ds["particles.dx_m"].values:
        member = Z.sel({"particles.dx_m": dx})
        if ds.status.sel({"particles.dx_m": dx}).item() != "completed":
            print(f"| {dx:g} | — | — | {ds.error.sel({'particles.dx_m': dx}).item()} | — |")
            continue
        ok = np.isfinite(member.values)
        z_at = np.interp(window[:, 0], T.values[ok], member.values[ok])
        err = np.mean(np.abs(z_at - window[:, 1]) / window[:, 1])
        z1, z2 = np.interp([1.0, 2.0], T.values[ok], member.values[ok])
        print(f"| {dx:g} | {int(ds.fluid_particles.sel({'particles.dx_m': dx}))} | "
              f"{z1:.3f}, {z2:.3f} | {100 * err:.1f} % | "
              f"{float(ds.wall_s.sel({'particles.dx_m': dx})):.1f} |")
        ax.plot(T.values[ok], member.values[ok], label=f"dx = {dx:g} m ({100 * err:.1f} %)")
    shown = ref[ref[:, 0] <= float(T.max())]
    ax.plot(shown[:, 0], shown[:, 1], "ko", mfc="none", label="Martin & Moyce (1952), a = 2.25 in")
    ax.set_xlim(0, float(T.max()))
    ax.set_ylim(1, float(Z.max()) + 0.2)
    ax.set_xlabel(r"$T = t\sqrt{2g/a}$")
    ax.set_ylabel(r"$Z = x_{front}/a$")
    ax.set_title("Surge front against resolution (one sweep, sweep.nc)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)


if __name__ == "__main__":
    main()
