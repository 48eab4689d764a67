"""Validation study: the still tank's first sloshing mode against linear wave theory.

The tank is the bundled ``still_tank`` (1 m wide, 0.5 m of water). The run starts from linear
theory's velocity field of mode 1 at the instant of zero elevation, amplitude a = 0.01 m
(ka = 0.03), and records the fluid's horizontal centroid, which oscillates with the mode. The
reference is the dispersion relation w^2 = g k tanh(k d), k = pi / L
(../shared/reference/README.md, "Linear waves"): T = 1.1818 s. Water's own viscous damping is
about 1e-4 of the amplitude per period here, so every larger loss is numerical.

    python bench/standing_wave.py                 # dx = 0.02 m, the four schemes, 4.5 s
    python bench/standing_wave.py --dx 0.01 --schemes default --tf 3
    python bench/standing_wave.py --schemes projection --plot /tmp/projection.png

Each scheme runs at its own steps (default, projection and ppe adaptive, the paper's scheme its
fixed 5e-4 s).
Uses the ``StandingWave`` plugin of tests/test_validation.py (the test and this study measure
the same thing). Prints a Markdown table; ``--plot`` draws the centroids. Never part of
the test run.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: scheme -> (case, overrides)
CASES = {"default": ("still_tank", {}), "paper": ("still_tank_paper", {}),
         "ppe": ("still_tank", {"scheme.name": "ppe"}),
         "projection": ("still_tank", {"scheme.name": "projection"})}


def _standing_wave_class():
    spec = importlib.util.spec_from_file_location("test_validation",
                                                  ROOT / "tests" / "test_validation.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.StandingWave


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.02, help="particle spacing [m]")
    ap.add_argument("--tf", type=float, default=4.5, help="simulated time [s]")
    ap.add_argument("--schemes", nargs="+", default=["default", "projection", "paper", "ppe"],
                    choices=list(CASES))
    ap.add_argument("--plot", default=None, metavar="PNG",
                    help="draw the centroids to this file (docs: docs/img/standing_wave.png)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a case override, as for sphframe run")
    args = ap.parse_args(argv)

    import sphframe
    from sphframe.case import parse_value

    over = {k: parse_value(v) for k, v in (a.split("=", 1) for a in args.set)}
    StandingWave = _standing_wave_class()
    rows, curves = [], {}
    for scheme in args.schemes:
        wave = StandingWave(1.0, 0.5, 0.01)
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            case, scheme_over = CASES[scheme]
            keys = {k.replace(".", "__"): v for k, v in {**scheme_over, **over}.items()}
            res = sphframe.run(case, plugins=[wave], out=tmp, output__writers=[],
                               output__progress=False, tf=args.tf, dx=args.dx, **keys)
        period, decay = wave.period_and_decay()
        t_lin = 2.0 * np.pi / wave.omega
        solver = res.summary.get("solver", {})
        iters = "/".join(f"{solver[k]['mean']:.0f}" for k in
                         ("pressure_projection.iterations", "pressure_projection.sbp_iterations")
                         if k in solver) or "-"
        rows.append((scheme, res.summary["steps"], period, (period / t_lin - 1.0) * 100.0,
                     (1.0 - decay) * 100.0, time.perf_counter() - t0, iters))
        curves[scheme] = (np.array(wave.t), np.array(wave.xc))
    print(f"linear theory: T = {t_lin:.4f} s (dx = {args.dx} m)\n")
    print("| scheme | steps | period (s) | vs linear theory | amplitude lost per period | wall (s) "
          "| mean iterations per step (projection/correction) |")
    print("|---|---|---|---|---|---|---|")
    for s, n, p, e, loss, w, it in rows:
        print(f"| {s} | {n} | {p:.4f} | {e:+.1f} % | {loss:.1f} % | {w:.1f} | {it} |")

    if args.plot is None:
        return 0
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2))
    t = np.linspace(0.0, args.tf, 600)
    amp = 2.0 * 0.01 * 1.0 / (np.pi ** 2 * 0.5)   # centroid of a cos(kx) over the tank
    ax.plot(t, amp * np.sin(wave.omega * t), "k--", lw=1, label="linear theory, undamped")
    for scheme, (tt, xc) in curves.items():
        ax.plot(tt, xc, label=f"sphframe, {scheme} scheme")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("fluid centroid x − L/2 (m)")
    ax.set_title(f"Standing wave, mode 1, a = 0.01 m, dx = {args.dx} m")
    ax.legend(fontsize=7, ncol=2, loc="lower left")
    ax.set_ylim(-1.7 * amp, 1.4 * amp)
    fig.tight_layout()
    fig.savefig(args.plot, dpi=110)
    print(f"\nplot: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
