"""Bingham fluids against the plastic solutions of ../shared/reference/README.md: the channel's
plug (cases/poiseuille_bingham.toml) and the slump's run-out (cases/bingham_slump.toml), both
run with the implicit viscous step at 10^3-10^4 times the explicit viscous limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sphframe

pytestmark = pytest.mark.validation  # against a named reference

RHO, F, L = 1000.0, 2e-4, 1e-3
G = RHO * F                      # driving pressure gradient [Pa/m]
TAU_Y, MU_P = 5e-5, 1e-3         # cases/poiseuille_bingham.toml
Y0 = TAU_Y / G                   # plug half-width [m]
U_PLUG = (G * L / 2 - TAU_Y) ** 2 / (2 * MU_P * G)


def bingham_channel(y):
    """Steady u(y) [m/s], y from the centreline."""
    s = np.maximum(G * np.abs(y) - TAU_Y, 0.0)
    return ((G * L / 2 - TAU_Y) ** 2 - s ** 2) / (2 * MU_P * G)


def plug_edge(y, u, dx):
    """Where the flowing layers' shear rate, fitted as a straight line in |y| (it is one for a
    Bingham fluid: du/d|y| = -(G|y| - tau_y)/mu_p), extrapolates to zero: the plug edge as a
    velocity profile shows it. Rows with under 10 % of the wall's shear are left out, so the
    fit reads the yielded layers only."""
    rows = np.unique(np.round(y / dx - 0.5))
    ym = np.array([y[np.abs(y / dx - 0.5 - r) < 0.25].mean() for r in rows])
    um = np.array([u[np.abs(y / dx - 0.5 - r) < 0.25].mean() for r in rows])
    half = ym < 0
    a, b = -ym[half][::-1], um[half][::-1]
    slope, mid = np.diff(b) / np.diff(a), 0.5 * (a[1:] + a[:-1])
    used = np.abs(slope) > 0.1 * np.abs(slope).max()
    k, c = np.polyfit(mid[used], slope[used], 1)
    return -c / k


def test_bingham_channel_plug_width_and_speed(tmp_path):
    res = sphframe.run("poiseuille_bingham", out=str(tmp_path / "r"), output__writers=[],
                       output__progress=False)
    s = res.summary
    assert s["status"] == "completed"
    assert s["solver"]["viscosity.iterations"]["mean"] > 0   # the implicit step ran
    dx = s["dx_m"]
    explicit_dt = 0.125 * (1.3 * dx) ** 2 * RHO / (TAU_Y * 1e4 + MU_P)
    assert s["dt_s"] > 1000 * explicit_dt
    p = res.particles
    y, u = p.position[: p.n_fluid, 1] - L / 2, p.velocity[: p.n_fluid, 0]
    # the plug: measured 0.14 dx wide of tau_y/(rho F) (21 December 2026); the issue: one dx
    assert abs(plug_edge(y, u, dx) - Y0) < dx
    # its speed: measured 0.2 % below (6 % with 20 particles across, docs/validation.md)
    centre = u[np.abs(y) < dx].mean()
    assert centre == pytest.approx(U_PLUG, rel=0.05)
    exact = bingham_channel(y)
    l2 = np.sqrt(np.mean((u - exact) ** 2) / np.mean(exact ** 2))
    assert l2 < 0.03, f"steady L2 error {l2:.4f} (measured 0.0069)"


class Front:
    def __init__(self):
        self.series = []

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        p = sim.particles
        self.series.append((sim.t, p.position[: p.n_fluid, 0].max()))


def test_bingham_slump_stops_at_the_plastic_run_out(tmp_path):
    front = Front()
    res = sphframe.run("bingham_slump", plugins=[front], out=str(tmp_path / "r"),
                       output__writers=[], output__progress=False)
    s = res.summary
    assert s["status"] == "completed"
    case = res.case
    tau_y = case["rheology"]["tau_y_Pa"]
    g = 9.81
    lo, hi = (np.array(case["fluid"]["blocks"][0][k]) for k in ("lo_m", "hi_m"))
    width, height = hi - lo
    dx = s["dx_m"]
    t, x = np.array(front.series).T
    x = x + dx / 2                                   # the front edge, not the last centre
    # Measured 25 December 2026, this test's run (the bundled case to its end, 698 steps;
    # `python bench/bingham_slump.py` runs the same case): front speed over the last 0.5 s
    # 4.96e-4 m/s (0.035 % of sqrt(gH)); run-out 0.2728 m against the shallow plastic
    # solution's 0.2997 m, 9.0 % short.
    # Stopped: "a front speed far below sqrt(gH)" (a regularised law creeps); 0.1 % allows
    # about 3x the measured creep.
    last = t >= t[-1] - 0.5
    speed = (x[last][-1] - x[last][0]) / (t[last][-1] - t[last][0])
    assert speed < 1e-3 * math.sqrt(g * height), speed
    # The run-out against the shallow plastic solution (Nye 1951; Liu & Mei 1989): short, as it
    # must be, because the wall holds a strip tau_y/(rho g) = 1.7 cm wide at full height, which
    # the theory has not. Short by 6-12 %: the measured 9.0 % with 3 points either way (it
    # was 8 % before the 21 December changes); no longer 20 % around the solution.
    k = tau_y / (RHO * g)
    x_f = (3 * width * height / (2 * math.sqrt(2 * k))) ** (2 / 3)
    assert -0.12 < x[-1] / x_f - 1.0 < -0.06, (x[-1], x_f)
    assert x[-1] > 2.5 * width                      # it did collapse
