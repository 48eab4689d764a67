"""Linear stability of one time step about hydrostatic rest (the default scheme).

A small tank (0.3 m x 0.2 m of water, dx = 0.02 m) is brought to rest. The step map is then
differentiated by finite differences: every component of the state that a step carries forward
(fluid positions and velocities, the pressure and density of every particle) is perturbed in
turn and one step is taken. A scheme that keeps water at rest for good has no eigenvalue of that
Jacobian with modulus above 1.

The default scheme's implicit orthogonal projection has none, at the step it takes at rest
(``time.dt_max_s``) and at a small one, with its summation-by-parts surface correction and
without it (the ``projection`` scheme), and it removes gravity at rest exactly in one step. (The
explicit configuration that was the bundled still tank before it had a corner mode growing by
1.00069 per step: docs/design/0008-explicit-pressure-at-rest.md.)
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

import sphframe
from sphframe_isph import boundary as isph_boundary

pytestmark = pytest.mark.validation  # long runs: left out by -m "not validation"

CASES = Path(__file__).resolve().parent.parent / "cases"

# the finite differences measure the exact step map: the solve is converged far below the
# response to the perturbations (the default rtol = 1e-6 is relative to the whole g dt)
SMALL_TANK = {"fluid.blocks": [{"lo_m": [0.0, 0.0], "hi_m": [0.3, 0.2]}],
              "boundaries.tank.size_m": [0.3, 0.4], "output.writers": [],
              "output.progress": False, "time.end_s": 100.0,
              "steps.pressure_projection.rtol": 1e-12}


def projection_case() -> dict:
    """The bundled still tank: the default scheme."""
    with open(CASES / "still_tank.toml", "rb") as f:
        return tomllib.load(f)


def step_jacobian(case, overrides: dict, t_rest_s: float = 1.0, dt: float = 5e-4):
    """Finite-difference Jacobian of one step of ``dt`` [s] at t = t_rest_s (reached in steps
    of ``dt``), in units scaled so that its entries are comparable (position 2e-6 m, velocity
    1e-4 m/s, pressure 1 Pa, density 1e-3 kg/m^3), and the simulation it was taken from."""
    sim = sphframe.prepare(case, {**SMALL_TANK, **overrides})
    sim.dt = dt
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


@pytest.fixture(scope="module", params=[5e-4, 3e-3], ids=["dt=5e-4", "dt=dt_max_s"])
def projection_jacobian(request):
    return step_jacobian(projection_case(), {}, t_rest_s=0.5, dt=request.param)


def test_projection_is_at_rest(projection_jacobian):
    _, sim = projection_jacobian
    p = sim.particles
    assert np.abs(p.velocity[: p.n_fluid]).max() < 1e-6


def test_projection_step_has_no_growing_mode(projection_jacobian):
    # at a small step and at the step the default takes at rest (time.dt_max_s): measured
    # 1 + 1.8e-10 at 5e-4 s and 1 + 1.1e-8 at 3e-3 s (1 + 1.6e-10 and 1 + 7.5e-9 with the
    # correction's carried warm start, 21 December 2026). At rest the surface correction's
    # warm-started, regularised column solve changes smoothly with the positions
    # (unregularised, a mode grew at rest).
    jac, sim = projection_jacobian
    if sim.dt > 5e-4:
        assert sim.dt == sim.case["time"]["dt_max_s"]
    growth = np.abs(np.linalg.eigvals(jac)).max()
    assert growth <= 1.0 + 1e-7, f"largest |eigenvalue| of the step map = 1 + {growth - 1:.2e}"


def test_projection_removes_gravity_at_rest_in_one_step():
    # at rest v** = g dt is the gradient of the hydrostatic pressure (zero on the surface
    # particles), which the corrected gradient and the static walls reproduce exactly, so the
    # orthogonal projection removes all of it
    sim = sphframe.prepare(projection_case(), {**SMALL_TANK, "fluid.initial_pressure": "zero"})
    sim.advance(5e-4)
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
    case.setdefault("scheme", {})["pressure_gradient"] = "symmetric"
    with pytest.raises(sphframe.CaseError, match="scheme.pressure_gradient.*'symmetric'"):
        sphframe.prepare(case, SMALL_TANK)


def test_tank_pressure_map_agrees_with_update_pressure():
    # the solver relies on the map; the other steps see what update_pressure sets
    sim = sphframe.prepare(projection_case(), SMALL_TANK)
    p = sim.particles
    nf = p.n_fluid
    sim.nbrs.build(p.position)
    rng = np.random.default_rng(3)
    p.pressure[:nf] = rng.uniform(0.0, 2000.0, nf)
    (tank, pmap), = isph_boundary.pressure_maps(sim.boundaries, p, sim.nbrs)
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
    isph_boundary.update_pressure(sim.boundaries, p, sim.nbrs, sim.dt)
    (tank, pmap), = isph_boundary.pressure_maps(sim.boundaries, p, sim.nbrs)
    reached = np.unique(pmap.rows)
    exact = 1000.0 * 9.81 * (y_s - p.position[reached, 1])
    assert np.allclose(p.pressure[reached], exact, rtol=1e-12, atol=1e-8)


def _rest_and_growth(scheme: str, dt: float):
    """(max fluid |v| at rest [m/s], largest |eigenvalue| of the step map) of a named scheme."""
    jac, sim = step_jacobian(projection_case(), {"scheme.name": scheme}, t_rest_s=0.5, dt=dt)
    p = sim.particles
    return np.abs(p.velocity[: p.n_fluid]).max(), np.abs(np.linalg.eigvals(jac)).max()


@pytest.mark.parametrize("dt", [5e-4, 3e-3], ids=["dt=5e-4", "dt=dt_max_s"])
def test_ppe_step_grows_too_slowly_to_lift_round_off(dt):
    # The consistent pressure Poisson equation is not an orthogonal projection, so nothing
    # bounds the step map's eigenvalues by 1. What docs/method.md says it does: the largest is
    # 1.000039 at 5e-4 s (a position mode) and 1.00015 at 3e-3 s (a surface wave), "too slow
    # to lift round-off in 60 s" (the still tank stays below 3e-7 m/s for 60 s). As a rate,
    # ln(lambda)/dt = 0.078 and 0.050 per second: over 60 s a factor of 108 and 20 on
    # round-off. Bound: 0.1 per second (a factor below 400 in 60 s), 28 % above the larger.
    vmax, growth = _rest_and_growth("ppe", dt)
    assert vmax < 1e-6
    rate = np.log(growth) / dt
    assert rate < 0.1, f"largest |eigenvalue| of the step map = {growth:.7f}: {rate:.3f}/s"


@pytest.mark.parametrize("dt", [5e-4, 3e-3], ids=["dt=5e-4", "dt=dt_max_s"])
def test_plain_projection_step_has_no_growing_mode(dt):
    # without the surface correction, the largest eigenvalue is a zig-zag of the rows below
    # the surface that grows at a fixed rate per second whatever the step: 1.0000008 at
    # 5e-4 s, 1.0000048 at 3e-3 s, 1.000024 at 1e-2 s (without the grid-scale penalty
    # 1.0000028, 1.0000168, 1.000056), which sets dt_max_s
    vmax, growth = _rest_and_growth("projection", dt)
    assert vmax < 1e-6
    assert growth <= 1.0 + 2e-5, f"largest |eigenvalue| of the step map = {growth:.7f}"
