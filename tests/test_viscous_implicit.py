"""The backward-Euler viscous step (plugins/sphframe_isph/viscous_implicit.py): its matrix is the
explicit Morris operator's, it conserves momentum and dissipates energy at any dt, it obeys the
maximum principle, and it reduces to the explicit step as dt -> 0; the pair mean of eta."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sps

from test_operators import DX, H, RHO0, Set
from helpers_lattice import square_lattice
from sphframe_isph import pair_kernels as op
from sphframe_isph import viscous_implicit as vi

EPS2 = 0.01 * H ** 2


@pytest.fixture(scope="module")
def cloud():
    """A disordered 20 x 20 set with non-uniform masses, densities and viscosities spanning
    four decades (a yield-stress fluid's range)."""
    rng = np.random.default_rng(7)
    pos = square_lattice(20, DX) + rng.uniform(-0.25, 0.25, (400, 2)) * DX
    s = Set(np.ascontiguousarray(pos), RHO0 * DX * DX * rng.uniform(0.9, 1.1, 400),
            RHO0 * rng.uniform(0.95, 1.05, 400))
    s.eta = 10.0 ** rng.uniform(-3.0, 1.0, s.n)
    s.rng = rng
    return s


def explicit_limit(s):
    return 0.125 * H ** 2 * RHO0 / s.eta.max()


def solve(s, v, dt, n_fluid=None, wall_distance=None, mirror_max=0.0, logarithmic=False,
          forcing=None, rtol=1e-13):
    nf = s.n if n_fluid is None else n_fluid
    step = vi.BackwardEulerViscosity(nf, 2)
    wd = np.ones(s.n) if wall_distance is None else wall_distance
    f = np.zeros((nf, 2)) if forcing is None else forcing
    out = v.copy()
    it, res = step(s.pairs, s.mass, s.rho, out, f, s.eta, EPS2, wd, mirror_max, logarithmic,
                   dt, rtol, 5000)
    assert res <= rtol
    return out, step


def test_momentum_is_conserved_and_energy_dissipated_at_any_step(cloud):
    s = cloud
    v = s.rng.normal(0.0, 1.0, (s.n, 2))
    for factor in (0.5, 1e3, 1e6):
        u, _ = solve(s, v, factor * explicit_limit(s))
        p0, p1 = (s.mass[:, None] * v).sum(axis=0), (s.mass[:, None] * u).sum(axis=0)
        scale = (s.mass[:, None] * np.abs(v)).sum()
        assert np.abs(p1 - p0).max() < 1e-10 * scale, factor
        e0, e1 = (s.mass * (v ** 2).sum(axis=1)).sum(), (s.mass * (u ** 2).sum(axis=1)).sum()
        assert e1 < e0, factor
    # a million times the explicit limit: the velocities are all but equalised
    assert np.std(u, axis=0).max() < 0.05 * np.std(v, axis=0).max()


def test_maximum_principle_at_a_million_times_the_explicit_limit(cloud):
    # I - dt L is an M-matrix with row sums 1: no component grows beyond its range
    s = cloud
    v = s.rng.uniform(-1.0, 1.0, (s.n, 2))
    u, _ = solve(s, v, 1e6 * explicit_limit(s))
    assert np.all(u.max(axis=0) <= v.max(axis=0) + 1e-9)
    assert np.all(u.min(axis=0) >= v.min(axis=0) - 1e-9)


def test_small_steps_reduce_to_the_explicit_step(cloud):
    s = cloud
    v = s.rng.normal(0.0, 1.0, (s.n, 2))
    acc = np.zeros((s.n, 2))
    op.viscous_laplacian(s.pairs, s.mass, s.rho, v, s.eta, EPS2, np.ones(s.n), 0.0, False, s.n,
                         0, s.n, acc)
    for factor, tol in ((1e-2, 2e-2), (1e-3, 2e-3)):
        dt = factor * explicit_limit(s)
        u, _ = solve(s, v, dt)
        rel = np.abs((u - v) / dt - acc).max() / np.abs(acc).max()
        assert rel < tol, (factor, rel)   # backward minus forward Euler: O(dt)


@pytest.mark.parametrize("mirror_max", [0.0, 1.5], ids=["walls-own-velocity", "mirror"])
@pytest.mark.parametrize("logarithmic", [False, True], ids=["arithmetic", "logarithmic"])
def test_the_matrix_is_the_explicit_operator(cloud, mirror_max, logarithmic):
    # A x - b = -m dt (L x) for the explicit kernel's L (rows scaled by the masses, which
    # makes A symmetric), boundary particles included: the last 80 particles act as walls
    # (their own velocities, or Morris' mirror with distances)
    s = cloud
    nf = s.n - 80
    x = s.rng.normal(0.0, 1.0, (s.n, 2))
    wd = s.rng.uniform(0.1, 1.0, s.n) * DX
    dt = 1e3 * explicit_limit(s)
    _, step = solve(s, x, dt, nf, wd, mirror_max, logarithmic)
    A = step.A
    M = sps.csr_matrix((A.values[: A.indptr[nf], 0], A.indices[: A.indptr[nf]], A.indptr),
                       shape=(nf, nf))
    acc = np.zeros((s.n, 2))
    op.viscous_laplacian(s.pairs, s.mass, s.rho, x, s.eta, EPS2, wd, mirror_max, logarithmic,
                         nf, 0, nf, acc)
    lhs = (M @ x[:nf] - step.rhs) / s.mass[:nf, None]
    assert np.abs(lhs + dt * acc[:nf]).max() < 1e-9 * dt * np.abs(acc[:nf]).max()
    asym = abs(M - M.T).max()
    assert asym < 1e-12 * abs(M).max(), asym


def test_the_increment_balances_the_predicted_forces(cloud):
    # the step returns v + (u - v~), u the solution for v~ = v + dt f: a uniform forcing on a
    # set without walls is a uniform translation the viscosity does not resist
    s = cloud
    v = s.rng.normal(0.0, 1.0, (s.n, 2))
    f = np.tile([3.0, -2.0], (s.n, 1))
    dt = 1e3 * explicit_limit(s)
    u_f, _ = solve(s, v, dt, forcing=f)
    u_0, _ = solve(s, v, dt)
    assert np.abs(u_f - u_0).max() < 1e-9


def test_pair_viscosity_means():
    assert op.pair_viscosity(2.0, 3.0, False) == 5.0
    assert op.pair_viscosity(1.0, math.e, True) == pytest.approx(2.0 * (math.e - 1.0), rel=1e-14)
    assert op.pair_viscosity(math.e, 1.0, True) == pytest.approx(2.0 * (math.e - 1.0), rel=1e-14)
    # continuous through the series branch at q -> 1, and between the harmonic and arithmetic
    for q in (1.0 + 1e-9, 1.0 + 9.9e-4, 1.0 + 1.1e-3, 10.0, 1e4):
        m = op.pair_viscosity(1.0, q, True) / 2.0
        assert 2.0 * q / (1.0 + q) - 1e-15 <= m <= (1.0 + q) / 2.0 + 1e-15
        assert m == pytest.approx((q - 1.0) / math.log(q), rel=1e-6)
    assert op.pair_viscosity(0.0, 1.0, True) == 0.0
