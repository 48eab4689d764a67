"""Start-up plane Poiseuille flow against Morris, Fox & Zhu (1997)'s series solution
(../shared/reference/README.md): the bundled cases/poiseuille.toml, plates L = 1 mm apart,
20 particles across, periodic in x, F = 2e-4 m/s^2, nu = 1e-6 m^2/s."""

from __future__ import annotations

import numpy as np
import pytest

import sphframe


pytestmark = pytest.mark.validation  # against a named reference

NU, L, F = 1e-6, 1e-3, 2e-4
U_MAX = F * L ** 2 / (8 * NU)
TIMES = {0.0225: 0.1786, 0.045: 0.3388, 0.1125: 0.6600, 0.225: 0.8880}   # centreline u/u_max


def series(y, t, terms=200):
    u = F / (2 * NU) * y * (L - y)
    for n in range(terms):
        k = 2 * n + 1
        u = u - (4 * F * L ** 2 / (NU * np.pi ** 3 * k ** 3) * np.sin(k * np.pi * y / L)
                 * np.exp(-k ** 2 * np.pi ** 2 * NU * t / L ** 2))
    return u


class Probe:
    """Centreline u/u_max at the reference times, and the profile at the end."""

    def __init__(self):
        self.centre = {}

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        for t in TIMES:
            if abs(sim.t - t) < 1e-12:
                p = sim.particles
                y, u = p.position[: p.n_fluid, 1], p.velocity[: p.n_fluid, 0]
                self.centre[t] = u[np.abs(y - L / 2) < 0.75 * sim.ctx.dx_m].mean() / U_MAX


def _run(tmp_path, **overrides):
    probe = Probe()
    res = sphframe.run("poiseuille", plugins=[probe], out=str(tmp_path / "r"),
                       output__writers=[], output__progress=False, **overrides)
    p = res.particles
    y, u = p.position[: p.n_fluid, 1], p.velocity[: p.n_fluid, 0]
    exact = series(y, res.summary["t_end_s"])
    l2 = np.sqrt(np.mean((u - exact) ** 2) / np.mean(exact ** 2))
    return probe.centre, l2, res.summary


def test_start_up_matches_the_series_and_the_steady_parabola(tmp_path):
    centre, l2, summary = _run(tmp_path)
    # 2.25e-4 s is under the explicit viscous limit (5.3e-4 s): 'auto' stays explicit
    assert summary["solver"]["viscosity.iterations"]["max"] == 0
    assert set(centre) == set(TIMES)
    for t, ref in TIMES.items():
        # the series itself at the centreline, to the 4 digits the reference gives
        assert series(np.array(L / 2), t) / U_MAX == pytest.approx(ref, abs=1e-4)
        # measured within 0.4 % (21 December 2026); the issue asks for 3 %
        assert centre[t] == pytest.approx(ref, rel=0.03), (t, centre[t])
    assert l2 < 0.02, f"steady profile L2 error {l2:.4f} (measured 0.011)"


def test_the_paper_viscous_term_misses_the_wall(tmp_path):
    # The paper's divergence form with walls at rest puts the no-slip on the wall-particle
    # line, half a dx behind the surface, and more (docs/validation.md, the Poiseuille table:
    # +0.02 %, +1.54 %, +7.28 %, +14.04 % at the four times, L2 37.6 % at 1 s). Measured again
    # 25 December 2026, this test's run (the bundled case with steps.viscosity.form =
    # "divergence", to its 1 s): centreline 0.17864, 0.34401, 0.70802, 1.01269 of u_max, L2
    # 0.3755 at 1 s, the docs' numbers to the last digit. The error
    # enters at the walls: at the first time it has not reached the centreline (0.5 % allowed,
    # measured 0.02 %); then the flow runs fast. The bands (+-1.5 points of u_max at 0.225 s,
    # +-0.02 on L2) hold this documented defect and fail if the form changes either way.
    centre, l2, _ = _run(tmp_path, steps__viscosity={"form": "divergence"})
    assert centre[0.0225] == pytest.approx(TIMES[0.0225], rel=0.005), centre
    assert centre[0.225] / TIMES[0.225] - 1.0 == pytest.approx(0.1404, abs=0.015), centre
    assert l2 == pytest.approx(0.3755, abs=0.02), f"steady profile L2 error {l2:.4f}"


def test_ten_times_the_explicit_limit_goes_implicit_and_stays_accurate(tmp_path):
    # dt = 2.25e-3 s, 4.2 times the explicit viscous limit: 'auto' takes the backward-Euler
    # step, whose start-up lags by at most 1 % (21 December 2026) and whose steady state is
    # the explicit one's
    centre, l2, summary = _run(tmp_path, time__dt_s=2.25e-3)
    assert summary["solver"]["viscosity.iterations"]["mean"] > 0
    for t, ref in TIMES.items():
        assert centre[t] == pytest.approx(ref, rel=0.03), (t, centre[t])
    assert l2 < 0.02, f"steady profile L2 error {l2:.4f} (measured 0.011)"


def test_explicit_integration_beyond_its_limit_blows_up(tmp_path):
    # the same step, forced explicit: forward Euler at 4.2 times its limit is unstable, the
    # reason the implicit step exists
    with pytest.raises(sphframe.RunAborted):
        _run(tmp_path, time__dt_s=2.25e-3,
             steps__viscosity={"form": "laplacian", "wall_velocity": "mirror",
                               "integration": "explicit"})
