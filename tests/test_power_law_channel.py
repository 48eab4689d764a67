"""Power-law fluids in the periodic channel (cases/poiseuille_power_law.toml) at steady state
against the analytic profile (../shared/reference/README.md)."""

from __future__ import annotations

import numpy as np
import pytest

import sphframe


pytestmark = pytest.mark.validation  # against a named reference

RHO, F, L = 1000.0, 2e-4, 1e-3


def analytic(y, n, k):
    """u(y) [m/s], y from the centreline, for tau = K gamma_dot^n driven by G = rho F."""
    h = L / 2
    return n / (n + 1) * (RHO * F / k) ** (1 / n) * (h ** ((n + 1) / n) - np.abs(y) ** ((n + 1) / n))


# K chosen for u_max ~ 2.5e-5 m/s; dt below the explicit viscous limit of each
@pytest.mark.parametrize("n,k,dt,measured", [(0.5, 2.6e-4, 5e-5, 0.0134), (1.5, 4.2e-3, 1e-4, 0.0111)],
                         ids=["n=0.5", "n=1.5"])
def test_steady_profile_matches_the_analytic_one(tmp_path, n, k, dt, measured):
    res = sphframe.run("poiseuille_power_law", dt=dt, out=str(tmp_path / "r"),
                       output__writers=[], output__progress=False,
                       rheology={"law": "power_law", "K_Pa_sn": k, "n": n,
                                 "gamma_dot_min_1_s": 1e-3})
    assert res.summary["status"] == "completed"
    p = res.particles
    y = p.position[: p.n_fluid, 1] - L / 2
    u = p.velocity[: p.n_fluid, 0]
    exact = analytic(y, n, k)
    l2 = np.sqrt(np.mean((u - exact) ** 2) / np.mean(exact ** 2))
    # measured 1.34 % (n = 0.5) and 1.11 % (n = 1.5) on 21 December 2026; the issue asks 3 %
    assert l2 < 0.03, f"steady L2 error {l2:.4f} (measured {measured})"
