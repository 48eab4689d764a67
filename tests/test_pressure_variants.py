"""The pressure-gradient and wall-pressure variants on an exact hydrostatic state.

Reference: hydrostatics, p = rho0 g (H - y), in the bundled still tank (H = 0.5 m, dx = 0.02 m).
With that pressure on every particle (fluid, walls, dummies, extended below the floor) and the
particles on their initial lattice, the pressure acceleration should be exactly -g:

* the Bonet-Lok corrected gradient is exact for a linear field at every fluid particle, free
  surface and corners included;
* the paper's symmetric gradient (Eq. 5) is not: its error is what drives the square lattice to
  rearrange (docs/validation.md, still tank);
* the extrapolated wall pressure reproduces the hydrostatic field on walls and dummies exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

import sphframe
from sphframe import FLUID

G = 9.81
RHO0 = 1000.0
H = 0.5


def _prepared(tmp_path, **over):
    sim = sphframe.prepare("still_tank_paper", {"out": str(tmp_path), "output.writers": [], **over})
    p = sim.particles
    sim.nbrs.build(p.position)
    p.pressure[:] = RHO0 * G * (H - p.position[:, 1])  # linear everywhere, walls included
    p.density[:] = RHO0
    return sim, p


def _pressure_acceleration(sim, p, gradient):
    from sphframe_isph.steps import PressureCorrection

    step = PressureCorrection(params={"pressure_gradient": gradient, "max_correction_gain": 3.0},
                              ctx=sim.ctx)
    step.setup(p)
    dt = 1.0e-3
    p.velocity[:] = 0.0
    step(p, sim.nbrs, dt)
    a, b = p.ranges[FLUID]
    return p.velocity[a:b] / dt  # = -(1/rho) grad P


def test_corrected_pressure_gradient_balances_gravity_exactly(tmp_path):
    sim, p = _prepared(tmp_path)
    acc = _pressure_acceleration(sim, p, "corrected")
    # -(1/rho) grad P = -(0, -rho g)/rho = (0, +g) at every fluid particle
    np.testing.assert_allclose(acc, np.broadcast_to([0.0, G], acc.shape), rtol=0, atol=1e-9 * G)


def test_symmetric_pressure_gradient_is_not_exact_on_the_lattice(tmp_path):
    # the paper's form conserves momentum but carries a zeroth-order error; near the surface and
    # walls it is far from g (what the corrected form removes)
    sim, p = _prepared(tmp_path)
    acc = _pressure_acceleration(sim, p, "symmetric")
    err = np.abs(acc - np.array([0.0, G])).max()
    assert err > 1.0e-2 * G


def test_extrapolated_wall_pressure_is_hydrostatic(tmp_path):
    sim, p = _prepared(tmp_path, **{"boundaries.tank.wall_pressure": "extrapolated"})
    tank = sim.boundaries.items[0]
    dt = 1.0e-3
    a, b = p.ranges[FLUID]
    p.velocity[:] = 0.0
    p.velocity[a:b] = sim.ctx.gravity_m_s2 * dt  # fluid at rest after the body force: v** = g dt
    exact = p.pressure.copy()
    p.pressure[b:] = -1.0  # to be overwritten
    tank.update_pressure(p, sim.nbrs, dt)
    pairs = sim.nbrs.pairs(p.position)
    count, index = pairs[0], pairs[1]
    reach = np.array([np.any(index[i, : count[i]] < b) for i in range(b, p.n)])
    assert reach.sum() > 100
    bnd = np.arange(b, p.n)
    np.testing.assert_allclose(p.pressure[bnd[reach]], exact[bnd[reach]], rtol=0,
                               atol=1e-9 * RHO0 * G * H)
    assert np.all(p.pressure[bnd[~reach]] == 0.0)  # no fluid in reach: 0


def test_extrapolated_wall_pressure_resists_fluid_moving_into_the_floor(tmp_path):
    # fluid moving down at v = 1 m/s onto the floor, at zero pressure: the projection's
    # normal-velocity condition dP/dn = rho v / dt, extrapolated from each fluid neighbour and
    # kernel-averaged, gives a floor particle P_w = (rho v / dt) sum_f W_wf (y_f - y_w) /
    # sum_f W_wf (20.8 kPa here, about rho v dx / dt), the pressure that stops the normal
    # motion within the step
    sim, p = _prepared(tmp_path, **{"boundaries.tank.wall_pressure": "extrapolated"})
    tank = sim.boundaries.items[0]
    dt, dx = 1.0e-3, sim.ctx.dx_m
    a, b = p.ranges[FLUID]
    p.velocity[:] = 0.0
    p.velocity[a:b, 1] = -1.0
    p.pressure[a:b] = 0.0
    tank.update_pressure(p, sim.nbrs, dt)
    pos, kernel = p.position, sim.ctx.kernel
    floor = np.where((pos[b:, 1] < 0) & (pos[b:, 1] > -dx)
                     & (np.abs(pos[b:, 0] - 0.5) < 0.3))[0] + b
    assert len(floor) > 20
    for w in floor:
        d = pos[a:b] - pos[w]
        r = np.linalg.norm(d, axis=1)
        near = r < kernel.support
        weight = kernel.w(r[near])
        exact = RHO0 * 1.0 / dt * (weight * d[near, 1]).sum() / weight.sum()
        assert p.pressure[w] == pytest.approx(exact, rel=1e-9)
    assert p.pressure[floor].mean() == pytest.approx(RHO0 / dt * 1.04 * dx, rel=1e-3)


def test_extrapolated_wall_pressure_is_hydrostatic_in_3d():
    # the same mechanism in three dimensions (the core's corrected gradient is dim-generic)
    import tomllib
    from pathlib import Path

    case = tomllib.loads((Path(__file__).parents[1] / "cases" / "still_tank_paper.toml").read_text())
    case["particles"].update(dim=3, dx_m=0.05)
    case["physics"] = {"gravity_m_s2": [0.0, 0.0, -G]}
    case["fluid"]["blocks"] = [{"lo_m": [0.0, 0.0, 0.0], "hi_m": [0.4, 0.4, 0.3]}]
    case["boundaries"]["tank"] = {"size_m": [0.4, 0.4, 0.5], "origin_m": [0.0, 0.0, 0.0],
                                  "wall_pressure": "extrapolated"}
    sim = sphframe.prepare(case, {"output.writers": []})
    p = sim.particles
    sim.nbrs.build(p.position)
    p.pressure[:] = RHO0 * G * (0.3 - p.position[:, 2])
    p.density[:] = RHO0
    exact = p.pressure.copy()
    dt = 1.0e-3
    a, b = p.ranges[FLUID]
    p.velocity[:] = 0.0
    p.velocity[a:b] = sim.ctx.gravity_m_s2 * dt
    p.pressure[b:] = -1.0
    sim.boundaries.items[0].update_pressure(p, sim.nbrs, dt)
    count, index = sim.nbrs.pairs(p.position)[:2]
    reach = np.array([np.any(index[i, : count[i]] < b) for i in range(b, p.n)])
    assert reach.sum() > 100
    bnd = np.arange(b, p.n)
    np.testing.assert_allclose(p.pressure[bnd[reach]], exact[bnd[reach]], rtol=0,
                               atol=1e-9 * RHO0 * G * 0.3)
