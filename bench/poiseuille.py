"""Start-up Poiseuille flow (cases/poiseuille.toml) against Morris et al. (1997)'s series, for
the viscous-term variants and with the whole paper's scheme. Never part of the tests.

    python bench/poiseuille.py

Prints, per variant, the centreline u/u_max at the reference times and the profile's relative
L2 error at 1 s (steady state), and writes bench/results/poiseuille.json.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

import sphframe

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_poiseuille import L, TIMES, U_MAX, Probe, series  # noqa: E402

PAPER_STEPS = ["viscosity", "body_force", "move_intermediate", "continuity", "pressure_explicit",
               "pressure_correction", "xsph", "move_final"]
VARIANTS = {
    "laplacian + mirror (the case)": {},
    "laplacian, walls at rest": {"steps__viscosity": {"form": "laplacian",
                                                      "wall_velocity": "zero"}},
    "divergence (the paper's term)": {"steps__viscosity": {"form": "divergence"}},
    "laplacian + mirror, whole paper scheme": {"scheme__steps": PAPER_STEPS},
}


def main() -> None:
    rows = {}
    for name, overrides in VARIANTS.items():
        probe = Probe()
        with tempfile.TemporaryDirectory() as tmp:
            res = sphframe.run("poiseuille", plugins=[probe], out=f"{tmp}/r",
                               output__writers=[], output__progress=False, **overrides)
        p = res.particles
        y, u = p.position[: p.n_fluid, 1], p.velocity[: p.n_fluid, 0]
        exact = series(y, 1.0)
        rows[name] = {"centre": {str(t): probe.centre[t] for t in TIMES},
                      "steady_centre": float(u[np.abs(y - L / 2) < 0.75 * 5e-5].mean() / U_MAX),
                      "steady_L2": float(np.sqrt(np.mean((u - exact) ** 2) / np.mean(exact ** 2)))}
        print(f"{name}: " + ", ".join(f"{probe.centre[t]:.4f} ({100 * (probe.centre[t] / ref - 1):+.2f} %)"
                                      for t, ref in TIMES.items())
              + f"; at 1 s centre {rows[name]['steady_centre']:.4f}, L2 {rows[name]['steady_L2']:.4f}")
    out = ROOT / "bench" / "results" / "poiseuille.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
