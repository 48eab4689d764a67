"""Linear stability of one time step about hydrostatic rest (the bundled still-tank configuration).

A small tank (0.3 m x 0.2 m of water, dx = 0.02 m) is run to t = 1 s, when it is at rest to
about 1e-4 m/s. The step map is then differentiated by finite differences: every component of
the state that a step carries forward (fluid positions and velocities, the pressure and density
of every particle) is perturbed in turn and one step is taken. A scheme that keeps water at rest
for good has no eigenvalue of that Jacobian with modulus above 1.

The bundled configuration has one: 1.00069 per step, a rotation of the particles round each
bottom corner, driven by the extrapolated walls' normal-velocity term (the growth scales with
it). Its e-folding time, 1 / (0.00069 / 5e-4 s) = 0.7 s, is what the full-size still tank shows
from about 5 s on, and the tank blows up at about 15 s (docs/validation.md). The test records
that as a strict xfail: it reports itself when the scheme is fixed.

The ``pressure_projection`` step (the orthogonal, least-squares projection) in the same tank has
no growing mode, and removes gravity at rest exactly in one step.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

import sphframe

CASES = Path(__file__).resolve().parent.parent / "cases"

SMALL_TANK = {"fluid.blocks": [{"lo_m": [0.0, 0.0], "hi_m": [0.3, 0.2]}],
              "boundaries.tank.size_m": [0.3, 0.4], "output.writers": [],
              "output.progress": False, "time.end_s": 100.0}


def projection_case() -> dict:
    """The bundled still tank with ``pressure_projection`` in place of ``pressure_explicit``,
    statically extrapolated walls and no shifting."""
    with open(CASES / "still_tank.toml", "rb") as f:
        case = tomllib.load(f)
    case["boundaries"]["tank"]["wall_pressure"] = "static"
    case["scheme"]["steps"] = ["body_force", "viscosity", "move_intermediate", "continuity",
                               "pressure_projection", "pressure_correction", "xsph",
                               "move_final"]
    for step in ("pressure_explicit", "shifting"):
        del case["steps"][step]
    case["steps"]["continuity"] = {"boundary_flux": False}
    return case


def step_jacobian(case, overrides: dict, t_rest_s: float = 1.0):
    """Finite-difference Jacobian of one step at t = t_rest_s, in units scaled so that its
    entries are comparable (position 2e-6 m, velocity 1e-4 m/s, pressure 1 Pa, density
    1e-3 kg/m^3), and the simulation it was taken from."""
    sim = sphframe.prepare(case, {**SMALL_TANK, **overrides})
    p = sim.particles
    nf, n = p.n_fluid, p.n
    for _ in range(int(round(t_rest_s / sim.dt))):
        sim.advance()
    state = [("position", nf, 2e-6), ("velocity", nf, 1e-4), ("pressure", n, 1.0),
             ("density", n, 1e-3)]

    def get():
        return np.concatenate([np.asarray(p[k][:m]).ravel() for k, m, _ in state])

    def put(x):
        o = 0
        for k, m, _ in state:
            a = p[k][:m]
            a[...] = x[o:o + a.size].reshape(a.shape)
            o += a.size

    scale = np.concatenate([np.full(np.asarray(p[k][:m]).size, s) for k, m, s in state])
    snapshot = {k: np.array(p[k]).copy() for k in p.fields}
    t0, step0 = sim.t, sim.step

    def restore():
        for k, v in snapshot.items():
            p[k][...] = v
        sim.t, sim.step = t0, step0

    x0 = get()
    restore()
    sim.advance()
    f0 = get()
    jac = np.empty((x0.size, x0.size))
    for c in range(x0.size):
        restore()
        x = x0.copy()
        x[c] += scale[c]
        put(x)
        sim.advance()
        jac[:, c] = (get() - f0) / scale[c]
    return jac * scale[None, :] / scale[:, None], sim


@pytest.fixture(scope="module")
def bundled_jacobian():
    jac, sim = step_jacobian("still_tank", {})
    return jac, sim


def test_jacobian_reproduces_rest(bundled_jacobian):
    # the linearisation is taken about rest: the state is at rest to 1e-4 m/s, else the
    # eigenvalues below would describe a moving flow
    _, sim = bundled_jacobian
    p = sim.particles
    assert np.abs(p.velocity[: p.n_fluid]).max() < 1e-3


@pytest.mark.xfail(strict=True, reason="known limitation of the bundled still-tank "
                   "configuration: a corner rotation mode grows by 0.07 % per step, fed by the "
                   "extrapolated walls' normal-velocity term; the full-size tank blows up at "
                   "about 15 s (docs/validation.md)")
def test_still_tank_step_has_no_growing_mode(bundled_jacobian):
    jac, _ = bundled_jacobian
    growth = np.abs(np.linalg.eigvals(jac)).max()
    assert growth <= 1.0 + 1e-5, f"largest |eigenvalue| of the step map = {growth:.6f}"


@pytest.fixture(scope="module")
def projection_jacobian():
    return step_jacobian(projection_case(), {}, t_rest_s=0.5)


def test_projection_is_at_rest(projection_jacobian):
    _, sim = projection_jacobian
    p = sim.particles
    assert np.abs(p.velocity[: p.n_fluid]).max() < 1e-4


def test_projection_step_has_no_growing_mode(projection_jacobian):
    jac, _ = projection_jacobian
    growth = np.abs(np.linalg.eigvals(jac)).max()
    assert growth <= 1.0 + 2e-5, f"largest |eigenvalue| of the step map = {growth:.6f}"


def test_projection_removes_gravity_at_rest_in_one_step():
    # at rest v** = g dt is the gradient of the hydrostatic pressure (zero on the surface
    # particles), which the corrected gradient and the static walls reproduce exactly, so the
    # orthogonal projection removes all of it
    sim = sphframe.prepare(projection_case(), {**SMALL_TANK, "fluid.initial_pressure": "zero"})
    sim.advance()
    p = sim.particles
    nf = p.n_fluid
    left = np.abs(p.velocity[:nf]).max() / (9.81 * sim.dt)
    assert left < 1e-6, f"max |v| after one step = {left:.2e} of g dt"
    y = p.position[:nf, 1]
    top = y[p["free_surface"][:nf] > 0.5].min()
    bottom = y < y.min() + 1e-9
    exact = 1000.0 * 9.81 * (top - y[bottom])
    assert np.allclose(p.pressure[:nf][bottom], exact, rtol=1e-6)


def test_projection_needs_static_walls():
    case = projection_case()
    case["boundaries"]["tank"]["wall_pressure"] = "solved"
    with pytest.raises(sphframe.CaseError, match="boundaries.tank.*wall_pressure = 'static'"):
        sphframe.prepare(case, SMALL_TANK)


def test_projection_needs_the_corrected_gradient():
    case = projection_case()
    case["steps"]["pressure_correction"]["gradient"] = "symmetric"
    with pytest.raises(sphframe.CaseError, match="pressure_correction.gradient"):
        sphframe.prepare(case, SMALL_TANK)


def test_tank_pressure_map_agrees_with_update_pressure():
    # the solver relies on the map; the other steps see what update_pressure sets
    sim = sphframe.prepare(projection_case(), SMALL_TANK)
    p = sim.particles
    nf = p.n_fluid
    sim.nbrs.build(p.position)
    rng = np.random.default_rng(3)
    p.pressure[:nf] = rng.uniform(0.0, 2000.0, nf)
    (tank, pmap), = sim.boundaries.pressure_maps(p, sim.nbrs)
    mapped = np.zeros(p.n)
    np.add.at(mapped, pmap.rows, pmap.weights * p.pressure[pmap.cols])
    mapped[pmap.offset_rows] += pmap.offset
    tank.update_pressure(p, sim.nbrs, sim.dt)
    assert np.allclose(mapped[nf:], p.pressure[nf:], rtol=1e-12, atol=1e-9)
    assert np.abs(p.pressure[nf:]).max() > 0.0


def test_tank_static_walls_continue_hydrostatic_pressure():
    # P_w = sum_f W (P_f + rho g.(r_w - r_f)) / sum_f W is exact for a hydrostatic fluid
    sim = sphframe.prepare(projection_case(), SMALL_TANK)
    p = sim.particles
    nf = p.n_fluid
    sim.nbrs.build(p.position)
    y_s = 0.3
    p.pressure[:nf] = 1000.0 * 9.81 * (y_s - p.position[:nf, 1])
    sim.boundaries.update_pressure(p, sim.nbrs, sim.dt)
    (tank, pmap), = sim.boundaries.pressure_maps(p, sim.nbrs)
    reached = np.unique(pmap.rows)
    exact = 1000.0 * 9.81 * (y_s - p.position[reached, 1])
    assert np.allclose(p.pressure[reached], exact, rtol=1e-12, atol=1e-8)
