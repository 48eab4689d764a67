"""SPH operators: consistency on a uniform lattice, pairwise conservation on a disordered set,
agreement with a NumPy transcription of each formula, and thread independence.

Lattice: 30 x 30, dx = 0.1, rho = 1000, m = rho dx^2, h = 1.3 dx, cubic spline, table radius = 2h.
"Interior" = farther than 2h + dx from the lattice edge, so every support is complete.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from helpers_lattice import build_table, interior, pair_geometry, pairs, square_lattice
from sphframe import operators as op
from sphframe_isph import pair_kernels as pk
from sphframe.kernels import Kernel, kernel_w

DX = 0.1
N_SIDE = 30
RHO0 = 1000.0
H = 1.3 * DX
ETA2 = (0.1 * H) ** 2
G = np.array([[0.3, -1.2], [0.7, 2.0]])  # a generic (non-symmetric, non-traceless) gradient


class Set:
    """A particle set with its neighbour table and flattened pair geometry."""

    def __init__(self, pos, mass, rho, name="cubic_spline"):
        self.pos, self.mass, self.rho = pos, mass, rho
        self.n = len(pos)
        self.kernel = Kernel(name, 2, H)
        self.kern = self.kernel.tuple
        self.nl = build_table(pos, self.kernel.support, kernel=self.kernel)
        self.pairs = self.nl.pairs(pos)
        self.count, self.index = self.nl.count, self.nl.index
        self.i, self.j = pairs(self.nl)
        self.rij, self.r, self.w, self.f = pair_geometry(pos, self.i, self.j, self.kern)

    def per_particle(self, values):
        """sum over pairs -> per target particle i."""
        out = np.zeros((self.n,) + values.shape[1:])
        np.add.at(out, self.i, values)
        return out


def make_lattice(name="cubic_spline"):
    pos = square_lattice(N_SIDE, DX)
    n = len(pos)
    s = Set(pos, np.full(n, RHO0 * DX * DX), np.full(n, RHO0), name)
    s.inner = interior(pos, (0.0, 0.0), (N_SIDE * DX,) * 2, 2.0 * H + DX)
    assert s.inner.sum() > 100
    return s


@pytest.fixture(scope="module")
def lattice():
    return make_lattice()


@pytest.fixture(scope="module")
def wendland_lattice():
    return make_lattice("wendland_c2")


@pytest.fixture(scope="module")
def disordered():
    """Randomly perturbed lattice with non-uniform masses and densities."""
    rng = np.random.default_rng(42)
    n_side = 20
    pos = square_lattice(n_side, DX) + rng.uniform(-0.25, 0.25, (n_side * n_side, 2)) * DX
    n = len(pos)
    mass = RHO0 * DX * DX * rng.uniform(0.9, 1.1, n)
    rho = RHO0 * rng.uniform(0.95, 1.05, n)
    s = Set(np.ascontiguousarray(pos), mass, rho)
    s.rng = rng
    return s


def moment(s):
    """M_i = sum_j (m_j/rho_j) (x_j - x_i) (x) grad_i W_ij (= +I in the continuum limit)."""
    vol = (s.mass / s.rho)[s.j]
    term = vol[:, None, None] * (-s.rij)[:, :, None] * (s.f[:, None] * s.rij)[:, None, :]
    return s.per_particle(term)


# ------------------------------------------------------------------ kernel sum (Shepard)

def test_shepard_sum_matches_lattice_value_and_is_one(lattice):
    s = lattice
    out = np.empty(s.n)
    op.shepard_sum(s.pairs, s.mass, s.rho, 0, s.n, out)
    o = np.arange(-4, 5) * DX
    x, y = np.meshgrid(o, o, indexing="ij")
    lattice_value = DX * DX * s.kernel.w(np.hypot(x, y)).sum()  # includes the self term
    np.testing.assert_allclose(out[s.inner], lattice_value, rtol=1e-12)
    assert np.all(np.abs(out[s.inner] - 1.0) < 1e-2)
    # at a corner only about a quarter of the support is filled (plus the self term and the
    # two edge rows): clearly deficient
    assert out[0] < 0.7


def test_shepard_sum_of_isolated_particle_is_self_term():
    pos = np.array([[0.0, 0.0], [10.0, 10.0]])
    mass, rho = np.array([2.0, 3.0]), np.array([1000.0, 990.0])
    kernel = Kernel("cubic_spline", 2, H)
    kern = kernel.tuple
    nl = build_table(pos, 2 * H, kernel=kernel)
    out = np.empty(2)
    op.shepard_sum(nl.pairs(pos), mass, rho, 0, 2, out)
    np.testing.assert_allclose(out, mass / rho * kernel_w(0.0, kern), rtol=1e-15)


# ------------------------------------------------------------------ linear fields on the lattice

def test_lattice_moment_is_close_to_identity(lattice):
    # the normalisation error that bounds how well first derivatives are reproduced
    m = moment(lattice)[lattice.inner]
    np.testing.assert_allclose(m, np.broadcast_to(np.eye(2), m.shape), atol=2e-2)
    np.testing.assert_allclose(m, np.broadcast_to(m[0], m.shape), atol=1e-13)


def test_velocity_gradient_of_linear_field_is_exact(lattice):
    s = lattice
    v = np.ascontiguousarray(s.pos @ G.T)  # v = G x, so d v_a / d x_b = G_ab
    out = np.empty((s.n, 2, 2))
    op.velocity_gradient(s.pairs, s.mass, s.rho, v, 0, s.n, out)
    m = moment(s)[s.inner]
    # exact for linear fields up to round-off, given the lattice moment ...
    np.testing.assert_allclose(out[s.inner], G @ m, rtol=0, atol=1e-10 * np.abs(G).max())
    # ... so it reproduces G to within the moment's deviation from the identity
    dev = np.abs(m - np.eye(2)).max()
    assert dev < 2e-2
    assert np.abs(out[s.inner] - G).max() <= 2 * np.abs(G).max() * dev + 1e-10


def test_continuity_rate_of_linear_field(lattice):
    s = lattice
    v = np.ascontiguousarray(s.pos @ G.T)
    out = np.empty(s.n)
    op.continuity_rate(s.pairs, s.mass, v, 0, s.n, 0, s.n, out)
    m = moment(s)[s.inner]
    # sum_j m_j (G r_ij) . F r_ij = -rho0 G : M   (D rho/Dt = -rho div v)
    expected = -RHO0 * np.einsum("ab,nab->n", G, m)
    np.testing.assert_allclose(out[s.inner], expected, rtol=1e-10)
    np.testing.assert_allclose(out[s.inner], -RHO0 * np.trace(G), rtol=2e-2)


def test_continuity_rate_of_rigid_rotation_is_zero(lattice):
    s = lattice
    omega = 1.7
    v = np.ascontiguousarray(s.pos @ np.array([[0.0, -omega], [omega, 0.0]]).T)
    out = np.empty(s.n)
    op.continuity_rate(s.pairs, s.mass, v, 0, s.n, 0, s.n, out)
    scale = RHO0 * omega  # size of the individual terms
    assert np.abs(out[s.inner]).max() < 1e-10 * scale


def test_gradient_symmetric_of_linear_field_on_lattice(lattice):
    s = lattice
    a_vec, b0 = np.array([2.0e3, -5.0e2]), 1.0e4
    a = s.pos @ a_vec + b0
    out = np.empty((s.n, 2))
    op.gradient_symmetric(s.pairs, s.mass, s.rho, a, 0, s.n, out)
    m = moment(s)[s.inner]
    # (A_i + A_j)/rho^2 = (2 A_i + (A_j - A_i))/rho^2: the 2 A_i part cancels on a symmetric
    # support, the rest is M^T a / rho
    expected = np.einsum("nca,c->na", m, a_vec) / RHO0
    roundoff = np.abs(a).max() / RHO0 * 20 * np.abs(s.f * s.r).max() * DX * DX
    np.testing.assert_allclose(out[s.inner], expected, rtol=0, atol=1e-12 * roundoff)
    np.testing.assert_allclose(out[s.inner], np.broadcast_to(a_vec / RHO0, expected.shape),
                               rtol=2e-2)


def test_gradient_symmetric_of_constant_is_zero_in_interior(lattice):
    s = lattice
    a = np.full(s.n, 1.0e5)
    out = np.empty((s.n, 2))
    op.gradient_symmetric(s.pairs, s.mass, s.rho, a, 0, s.n, out)
    scale = 2 * 1.0e5 / RHO0 * 20 * np.abs(s.f * s.r).max() * DX * DX
    assert np.abs(out[s.inner]).max() < 1e-12 * scale
    # but not at the free edge (where the missing half of the support pushes outward)
    assert np.abs(out[~s.inner]).max() > 1e-3 * scale


# ------------------------------------------------------------------ Laplacian (Shao & Lo)

@pytest.mark.parametrize("which,tol", [("lattice", 1e-2), ("wendland_lattice", 5e-2)])
def test_laplacian_of_quadratic_is_4_over_rho(which, tol, request):
    # cubic is at -1.6e-4, Wendland C2 (h = 1.3 dx) at -3.7 %: lattice error plus the eta shift
    s = request.getfixturevalue(which)
    a = (s.pos ** 2).sum(axis=1)
    out = np.empty(s.n)
    pk.laplacian(s.pairs, s.mass, s.rho, a, ETA2, 0, s.n, out)
    np.testing.assert_allclose(out[s.inner] * RHO0 / 4.0, 1.0, rtol=tol)


def test_laplacian_of_linear_field_is_zero(lattice):
    s = lattice
    a = s.pos @ np.array([3.0, -7.0]) + 11.0
    out = np.empty(s.n)
    diag, off = np.empty(s.n), np.empty(s.n)
    pk.laplacian(s.pairs, s.mass, s.rho, a, ETA2, 0, s.n, out)
    pk.laplacian_split(s.pairs, s.mass, s.rho, a, ETA2, 0, s.n, diag, off)
    # size of the individual terms K_ij (A_i - A_j), |A_i - A_j| <= |grad A| 2h
    scale = np.abs(diag) * np.hypot(3.0, 7.0) * 2 * H
    assert np.all(np.abs(out[s.inner]) < 1e-12 * scale[s.inner])


def test_laplacian_split_recombines_to_laplacian(disordered):
    s = disordered
    a = s.rng.normal(0.0, 1.0e4, s.n)
    out, diag, off = np.empty(s.n), np.empty(s.n), np.empty(s.n)
    pk.laplacian(s.pairs, s.mass, s.rho, a, ETA2, 0, s.n, out)
    pk.laplacian_split(s.pairs, s.mass, s.rho, a, ETA2, 0, s.n, diag, off)
    assert np.all(diag[s.count > 0] < 0.0)  # K_ij < 0: diagonally dominant sign
    scale = np.abs(diag * a) + np.abs(off)
    np.testing.assert_allclose(diag * a - off, out, rtol=0, atol=1e-12 * scale.max())
    # and diag itself is the split of A = 1
    ones = np.ones(s.n)
    d1, o1 = np.empty(s.n), np.empty(s.n)
    pk.laplacian_split(s.pairs, s.mass, s.rho, ones, ETA2, 0, s.n, d1, o1)
    np.testing.assert_allclose(o1, d1, rtol=1e-14)
    np.testing.assert_array_equal(d1, diag)


# ------------------------------------------------------------------ reference transcriptions

def test_operators_match_numpy_transcription(disordered):
    # each formula in the docstrings, evaluated pair by pair in NumPy on a disordered set
    s = disordered
    rng = np.random.default_rng(0)
    n, i, j, f, w, rij = s.n, s.i, s.j, s.f, s.w, s.rij
    m, rho = s.mass, s.rho
    a = rng.normal(0.0, 1.0e3, n)
    v = rng.normal(0.0, 1.0, (n, 2))
    tau = rng.normal(0.0, 10.0, (n, 2, 2))
    tau = 0.5 * (tau + tau.transpose(0, 2, 1))

    def close(got, ref):
        scale = np.abs(ref).max()
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * scale)

    out = np.empty(n)
    op.shepard_sum(s.pairs, m, rho, 0, n, out)
    close(out, m / rho * kernel_w(0.0, s.kern) + s.per_particle((m / rho)[j] * w))

    out = np.empty((n, 2))
    op.gradient_symmetric(s.pairs, m, rho, a, 0, n, out)
    c = m[j] * (a[i] / rho[i] ** 2 + a[j] / rho[j] ** 2) * f
    close(out, s.per_particle(c[:, None] * rij))

    out = np.empty((n, 2, 2))
    op.velocity_gradient(s.pairs, m, rho, v, 0, n, out)
    c = (m / rho)[j] * f
    close(out, s.per_particle(c[:, None, None] * (v[j] - v[i])[:, :, None] * rij[:, None, :]))

    out = np.empty((n, 2))
    op.divergence_symmetric(s.pairs, m, rho, tau, 0, n, out)
    t = tau[i] / rho[i, None, None] ** 2 + tau[j] / rho[j, None, None] ** 2
    close(out, s.per_particle((m[j] * f)[:, None] * np.einsum("pab,pb->pa", t, rij)))

    out = np.empty(n)
    op.continuity_rate(s.pairs, m, v, 0, n, 0, n, out)
    close(out, s.per_particle(m[j] * f * ((v[i] - v[j]) * rij).sum(axis=1)))

    out = np.empty(n)
    pk.laplacian(s.pairs, m, rho, a, ETA2, 0, n, out)
    k = 8 * m[j] * f * s.r ** 2 / ((rho[i] + rho[j]) ** 2 * (s.r ** 2 + ETA2))
    close(out, s.per_particle(k * (a[i] - a[j])))

    eps = 0.5
    out = np.empty((n, 2))
    pk.xsph_velocity(s.pairs, m, rho, v, eps, 0, n, 0, n, out)
    c = eps * 2 * m[j] / (rho[i] + rho[j]) * w
    close(out, v + s.per_particle(c[:, None] * (v[j] - v[i])))


# ------------------------------------------------------------------ conservation

def pair_scale(s, c):
    """sum over pairs of |m_i c_ij F_ij r_ij| (c broadcast per pair): the size of the terms
    that must cancel in a momentum sum."""
    return (np.abs(s.mass[s.i] * c * s.f)[:, None] * np.abs(s.rij)).sum()


def test_gradient_symmetric_conserves_momentum(disordered):
    s = disordered
    p = s.rng.normal(1.0e4, 3.0e3, s.n)
    out = np.empty((s.n, 2))
    op.gradient_symmetric(s.pairs, s.mass, s.rho, p, 0, s.n, out)
    total = (s.mass[:, None] * out).sum(axis=0)
    c = s.mass[s.j] * (p[s.i] / s.rho[s.i] ** 2 + p[s.j] / s.rho[s.j] ** 2)
    assert np.abs(total).max() < 1e-13 * pair_scale(s, c)


def _assert_stress_divergence_conserves_momentum(s, tau, acc):
    """sum_i m_i acc_i = 0 to round-off for the symmetric divergence of ``tau``: each pair's
    term is bounded by m |tau|max (2 per component, 2 components) / rho_min^2."""
    total = (s.mass[:, None] * acc).sum(axis=0)
    c = s.mass[s.j] * np.abs(tau).max() * 2 * 2 / s.rho.min() ** 2
    assert np.abs(acc).max() > 0
    assert np.abs(total).max() < 1e-13 * pair_scale(s, c)


def test_divergence_symmetric_conserves_momentum(disordered):
    s = disordered
    tau = s.rng.normal(0.0, 50.0, (s.n, 2, 2))
    tau = np.ascontiguousarray(0.5 * (tau + tau.transpose(0, 2, 1)))
    out = np.empty((s.n, 2))
    op.divergence_symmetric(s.pairs, s.mass, s.rho, tau, 0, s.n, out)
    _assert_stress_divergence_conserves_momentum(s, tau, out)


def test_viscous_pipeline_conserves_momentum(disordered):
    s = disordered
    n = s.n
    v = s.rng.normal(0.0, 1.0, (n, 2))
    grad = np.empty((n, 2, 2))
    d, gamma = np.empty((n, 2, 2)), np.empty(n)
    tau = np.empty((n, 2, 2))
    acc = np.empty((n, 2))
    eta = np.full(n, 1.0e-3)
    op.velocity_gradient(s.pairs, s.mass, s.rho, v, 0, n, grad)
    op.strain_rate(grad, 0, n, d, gamma)
    op.viscous_stress(d, eta, 0, n, tau)
    op.divergence_symmetric(s.pairs, s.mass, s.rho, tau, 0, n, acc)
    _assert_stress_divergence_conserves_momentum(s, tau, acc)


# ------------------------------------------------------------------ XSPH

def test_xsph_with_zero_eps_returns_v_exactly(disordered):
    s = disordered
    v = s.rng.normal(0.0, 1.0, (s.n, 2))
    out = np.empty_like(v)
    pk.xsph_velocity(s.pairs, s.mass, s.rho, v, 0.0, 0, s.n, 0, s.n, out)
    np.testing.assert_array_equal(out, v)


def test_xsph_leaves_uniform_velocity_unchanged(disordered):
    s = disordered
    v = np.tile([0.37, -1.25], (s.n, 1))
    out = np.empty_like(v)
    pk.xsph_velocity(s.pairs, s.mass, s.rho, v, 0.5, 0, s.n, 0, s.n, out)
    np.testing.assert_array_equal(out, v)


def test_xsph_conserves_momentum_of_closed_set(disordered):
    # the pair weight m_i m_j / (rho_i + rho_j) W_ij is symmetric, so the correction only moves
    # momentum between particles (holds for non-uniform m and rho too)
    s = disordered
    v = s.rng.normal(0.0, 1.0, (s.n, 2))
    out = np.empty_like(v)
    pk.xsph_velocity(s.pairs, s.mass, s.rho, v, 0.5, 0, s.n, 0, s.n, out)
    p0 = (s.mass[:, None] * v).sum(axis=0)
    p1 = (s.mass[:, None] * out).sum(axis=0)
    assert np.abs(out - v).max() > 1e-3  # the correction is not trivially zero
    scale = (s.mass[:, None] * np.abs(v)).sum()
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-13 * scale)


def test_xsph_ignores_neighbours_outside_j_range(disordered):
    s = disordered
    n_fluid = s.n // 2
    v = s.rng.normal(0.0, 1.0, (s.n, 2))
    out = np.empty_like(v)
    pk.xsph_velocity(s.pairs, s.mass, s.rho, v, 0.5, 0, n_fluid, 0,
                     n_fluid, out)
    keep = (s.i < n_fluid) & (s.j < n_fluid)
    i, j = s.i[keep], s.j[keep]
    c = 0.5 * 2 * s.mass[j] / (s.rho[i] + s.rho[j]) * s.w[keep]
    ref = v.copy()
    np.add.at(ref, i, c[:, None] * (v[j] - v[i]))
    np.testing.assert_allclose(out[:n_fluid], ref[:n_fluid], rtol=0, atol=1e-13)


# ------------------------------------------------------------------ ranges, threads, small kernels

def test_operators_write_only_rows_in_range(disordered):
    s = disordered
    i0, i1 = 37, 211
    a = s.rng.normal(0.0, 1.0, s.n)
    full, part = np.empty((s.n, 2)), np.full((s.n, 2), 12345.0)
    op.gradient_symmetric(s.pairs, s.mass, s.rho, a, 0, s.n, full)
    op.gradient_symmetric(s.pairs, s.mass, s.rho, a, i0, i1, part)
    np.testing.assert_array_equal(part[i0:i1], full[i0:i1])
    assert np.all(part[:i0] == 12345.0) and np.all(part[i1:] == 12345.0)

    full, part = np.empty(s.n), np.full(s.n, -1.0)
    pk.laplacian(s.pairs, s.mass, s.rho, a, ETA2, 0, s.n, full)
    pk.laplacian(s.pairs, s.mass, s.rho, a, ETA2, i0, i1, part)
    np.testing.assert_array_equal(part[i0:i1], full[i0:i1])
    assert np.all(part[:i0] == -1.0) and np.all(part[i1:] == -1.0)


def test_results_do_not_depend_on_thread_count(disordered):
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has a single thread on this machine")
    s = disordered
    p = s.rng.normal(1.0e4, 3.0e3, s.n)
    v = s.rng.normal(0.0, 1.0, (s.n, 2))
    results = []
    old = numba.get_num_threads()
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            g = np.empty((s.n, 2))
            gv = np.empty((s.n, 2, 2))
            op.gradient_symmetric(s.pairs, s.mass, s.rho, p, 0, s.n, g)
            op.velocity_gradient(s.pairs, s.mass, s.rho, v, 0, s.n, gv)
            results.append((g, gv))
    finally:
        numba.set_num_threads(old)
    for a, b in zip(*results):
        np.testing.assert_array_equal(a, b)


def test_strain_rate_and_viscous_stress_of_simple_shear():
    shear = 3.5
    grad = np.zeros((4, 2, 2))
    grad[:, 0, 1] = shear  # u = shear * y
    d, gamma = np.empty((4, 2, 2)), np.empty(4)
    op.strain_rate(grad, 0, 4, d, gamma)
    np.testing.assert_allclose(d[:, 0, 1], shear / 2, rtol=1e-15)
    np.testing.assert_allclose(d[:, 1, 0], shear / 2, rtol=1e-15)
    assert np.all(d[:, 0, 0] == 0.0) and np.all(d[:, 1, 1] == 0.0)
    np.testing.assert_allclose(gamma, shear, rtol=1e-15)
    eta = np.array([1.0e-3, 2.0e-3, 0.5, 1.0])
    tau = np.empty((4, 2, 2))
    op.viscous_stress(d, eta, 0, 4, tau)
    np.testing.assert_allclose(tau, 2.0 * eta[:, None, None] * d, rtol=1e-15)


def test_vector_helpers_touch_only_rows_in_range():
    x = np.arange(10.0).reshape(5, 2)
    y = np.ones((5, 2))
    op.axpy(y, 2.0, x, 1, 4)
    np.testing.assert_array_equal(y, np.r_[[[1.0, 1.0]], 1.0 + 2.0 * x[1:4], [[1.0, 1.0]]])
    s = np.zeros(5)
    op.axpy(s, -1.0, np.arange(5.0), 0, 5)
    np.testing.assert_array_equal(s, -np.arange(5.0))
    y = np.zeros((5, 2))
    op.add_uniform(y, np.array([0.0, -9.81]), 0.5, 2, 5)
    np.testing.assert_array_equal(y[:2], 0.0)
    np.testing.assert_array_equal(y[2:], np.tile([0.0, -4.905], (3, 1)))
    out = np.full(5, 7.0)
    op.affine(out, 1.0, 2.0, np.arange(5.0), 1, 3)
    np.testing.assert_array_equal(out, [7.0, 3.0, 5.0, 7.0, 7.0])


def test_kernel_sum_gradient_vanishes_inside_and_points_inward_at_edges(lattice):
    s = lattice
    out = np.empty((s.n, 2))
    op.kernel_sum_gradient(s.pairs, s.mass, s.rho, 0, s.n, out)
    ref = s.per_particle(((s.mass / s.rho)[s.j] * s.f)[:, None] * s.rij)
    scale = 20 * np.abs(s.f * s.r).max() * DX * DX
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12 * scale)
    assert np.abs(out[s.inner]).max() < 1e-12 * scale
    # towards the denser side: +x on the x = 0 face, -x on the x = L face
    mid = np.abs(s.pos[:, 1] - 1.5) < DX
    left, right = mid & (s.pos[:, 0] < DX), mid & (s.pos[:, 0] > N_SIDE * DX - DX)
    assert np.all(out[left, 0] > 0.1 * scale) and np.all(out[right, 0] < -0.1 * scale)


@pytest.mark.parametrize("where", ["lattice", "disordered"])
def test_corrected_gradient_of_linear_field_is_exact_everywhere(where, request):
    # With the Bonet-Lok correction a linear field's gradient is exact to round-off at every
    # particle, including the lattice edges where the kernel support is cut off.
    s = request.getfixturevalue(where)
    c, b0 = np.array([2.0e3, -5.0e2]), 1.0e4
    a = s.pos @ c + b0
    corr = np.empty((s.n, 2, 2))
    out = np.empty((s.n, 2))
    op.gradient_correction_matrix(s.pairs, s.mass, s.rho, 0, s.n, 0, s.n, corr)
    op.gradient_corrected(s.pairs, s.mass, s.rho, a, corr, 0, s.n, 0, s.n, out)
    np.testing.assert_allclose(out, np.broadcast_to(c, out.shape), rtol=0, atol=1e-9 * np.abs(c).max())
    # and the raw (uncorrected) form is off by the lattice moment, more so at the edges
    raw = np.einsum("nab,nb->na", np.linalg.inv(corr), out)
    assert np.abs(raw - c).max() > 1e-3 * np.abs(c).max()


def disordered_3d(seed, vary=False):
    """A 7 x 7 x 7 lattice (dx = 0.1) perturbed by up to 0.2 dx, its masses, densities and
    pair table; with ``vary`` the masses and densities are not uniform."""
    from helpers_lattice import build_table, square_lattice
    from sphframe.kernels import Kernel

    dx = 0.1
    rng = np.random.default_rng(seed)
    pos = square_lattice(7, dx, dim=3)
    pos = np.ascontiguousarray(pos + rng.uniform(-0.2, 0.2, pos.shape) * dx)
    n = len(pos)
    mass, rho = np.full(n, RHO0 * dx ** 3), np.full(n, RHO0)
    if vary:
        mass, rho = mass * rng.uniform(0.9, 1.1, n), rho * rng.uniform(0.95, 1.05, n)
    kernel = Kernel("cubic_spline", 3, 1.3 * dx)
    return pos, mass, rho, build_table(pos, 2.6 * dx, kernel=kernel).pairs(pos), rng


def test_gradient_correction_3d_linear_field_exact():
    pos, mass, rho, pairs, _ = disordered_3d(3)
    n = len(pos)
    c = np.array([1.0, -2.0, 3.0])
    corr, out = np.empty((n, 3, 3)), np.empty((n, 3))
    op.gradient_correction_matrix(pairs, mass, rho, 0, n, 0, n, corr)
    op.gradient_corrected(pairs, mass, rho, pos @ c, corr, 0, n, 0, n, out)
    np.testing.assert_allclose(out, np.broadcast_to(c, out.shape), rtol=0, atol=1e-10)


def test_3d_velocity_gradient_linear_field_and_stress_divergence_conserves_momentum():
    # the general-dimension loops (2-D has its own compiled loop): grad v of v = G x equals
    # G M_i at every particle, M_i the kernel moment (exact for linear fields, edges included);
    # the stress divergence of a random symmetric tau exchanges no total momentum
    pos, mass, rho, pairs, rng = disordered_3d(4, vary=True)
    n = len(pos)
    g3 = np.array([[0.3, -1.2, 0.5], [0.7, 2.0, -0.4], [-1.1, 0.2, 0.9]])
    grad, corr = np.empty((n, 3, 3)), np.empty((n, 3, 3))
    op.velocity_gradient(pairs, mass, rho, np.ascontiguousarray(pos @ g3.T), 0, n, grad)
    op.gradient_correction_matrix(pairs, mass, rho, 0, n, 0, n, corr)
    m = np.linalg.inv(corr).transpose(0, 2, 1)
    np.testing.assert_allclose(grad, g3 @ m, rtol=0, atol=1e-10 * np.abs(g3).max())
    tau = rng.normal(0.0, 10.0, (n, 3, 3))
    tau = np.ascontiguousarray(tau + tau.transpose(0, 2, 1))
    acc = np.empty((n, 3))
    op.divergence_symmetric(pairs, mass, rho, tau, 0, n, acc)
    total = (mass[:, None] * acc).sum(axis=0)
    assert np.abs(total).max() < 1e-12 * (mass[:, None] * np.abs(acc)).sum()
    assert np.abs(acc).max() > 0.0


# ------------------------------------------------------------------ consistent Laplacian

def test_consistent_laplacian_of_linear_field_is_zero_at_the_lattice_edge(lattice):
    # Eq. 7 alone reads a linear field as curved where the support is truncated (the lattice
    # edge stands in for a free surface); with the first-moment term it is zero at every
    # particle, edge and corners included, and unchanged in the interior
    s = lattice
    c = np.array([3.0, -7.0])
    a = s.pos @ c + 11.0
    diag, off = np.empty(s.n), np.empty(s.n)
    pk.laplacian_split(s.pairs, s.mass, s.rho, a, ETA2, 0, s.n, diag, off)
    scale = np.abs(diag) * np.hypot(*c) * 2 * H
    edge = ~s.inner
    assert np.all(np.abs(diag * a - off)[edge].max() > 0.05 * scale[edge].max())
    off_interior = off.copy()
    corr, grad = np.empty((s.n, 2, 2)), np.empty((s.n, 2))
    op.gradient_correction_matrix(s.pairs, s.mass, s.rho, 0, s.n, 0, s.n, corr)
    op.gradient_corrected(s.pairs, s.mass, s.rho, a, corr, 0, s.n, 0, s.n, grad)
    pk.laplacian_first_moment(s.pairs, s.mass, s.rho, grad, ETA2, 0, s.n, off)
    assert np.all(np.abs(diag * a - off) < 1e-10 * scale)
    np.testing.assert_allclose(off[s.inner], off_interior[s.inner], rtol=0, atol=1e-12 * scale.max())


def test_limit_correction_replaces_only_amplifying_matrices(lattice):
    # interior: L = identity-like (gain ~1); a straight edge: gain ~2, kept at max_gain 3; a
    # particle with two neighbours on one side: near-singular, replaced by the identity
    s = lattice
    corr = np.empty((s.n, 2, 2))
    op.gradient_correction_matrix(s.pairs, s.mass, s.rho, 0, s.n, 0, s.n, corr)
    before = corr.copy()
    replaced = op.limit_correction(corr, 3.0, 0, s.n)
    assert replaced == 0
    np.testing.assert_array_equal(corr, before)
    pos = np.array([[0.0, 0.0], [0.9 * DX, 0.05 * DX], [1.8 * DX, -0.05 * DX]])
    few = Set(pos, np.full(3, RHO0 * DX * DX), np.full(3, RHO0))
    c3 = np.empty((3, 2, 2))
    op.gradient_correction_matrix(few.pairs, few.mass, few.rho, 0, 3, 0, 3, c3)
    assert np.linalg.norm(c3[0]) > 3.0 * np.sqrt(2)
    assert op.limit_correction(c3, 3.0, 0, 3) == 3
    np.testing.assert_array_equal(c3, np.broadcast_to(np.eye(2), c3.shape))
