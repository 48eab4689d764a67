"""Backward-Euler viscous step, with Morris et al. (1997)'s pairwise viscous Laplacian
L_eta v = (1/rho) div(eta grad v) (:func:`sphframe_isph.pair_kernels.viscous_laplacian`) and eta lagged
at v^n (one Picard linearisation a step).

The step is taken on the velocity the time step is predicted to reach without viscosity,
v~ = v + dt f, with f the accelerations the other steps will apply (the body force, the last
step's pressure acceleration): u = (I - dt L)^-1 v~, and it returns v + (u - v~), its viscous
increment alone. So the viscous stress balances the forces of the same step: a steady channel
flow is exact at any dt (L u = -F), and a yield-stress fluid at rest holds its shape against
gravity rather than creeping at g dt every step before the viscosity sees it.

The explicit step is stable only for dt <= C h^2 rho / eta_max; a regularised yield-stress fluid
(Papanastasiou) has eta_max = tau_y m, 10^3-10^5 times its plastic viscosity, which drops that
limit to microseconds. Backward Euler has no such limit: the viscous operator is negative
semi-definite (each pair exchanges momentum down its velocity difference), so I - dt L is
diagonally dominant with a diagonal >= 1 for any dt, and its steady state is the one of the
explicit step exactly. The system is assembled once a step (a row per fluid particle: itself
and its fluid neighbours; fixed boundary particles move to the diagonal or the right-hand side)
and solved per velocity component by the compiled conjugate gradients of :mod:`sphframe.linalg`,
warm-started from v~. Each row is scaled by its particle's mass: m_i c_ij is symmetric in i and
j (pairs exchange momentum equally), so the scaled matrix is symmetric positive definite.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from sphframe.linalg import BlockRows, CGSolver
from sphframe.operators import FASTMATH

from .pair_kernels import viscous_pair


@njit(cache=True, parallel=True)
def _row_sizes(count, index, n_fluid, sizes):
    for i in prange(n_fluid):
        k = 1  # the diagonal
        for n in range(count[i]):
            if index[i, n] < n_fluid:
                k += 1
        sizes[i + 1] = k


@njit(cache=True)
def _prefix(indptr):
    indptr[0] = 0
    for i in range(1, indptr.shape[0]):
        indptr[i] += indptr[i - 1]


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _assemble_viscous_matrix(pairs, mass, rho, v_fluid, v, eta, eta2, wall_distance,
                             mirror_max, logarithmic, n_fluid, dt, indptr, indices, values,
                             rhs):
    """Row i of m_i (I - dt L) and of the right-hand side m_i (v~_i (``v_fluid``) + the
    boundary terms) (boundary velocities from ``v``, all particles).

    c_ij = -dt m_j eta_ij (r_ij . grad_i W_ij) / (rho_i rho_j (r_ij^2 + eta2)) >= 0, from
    :func:`sphframe_isph.pair_kernels.viscous_pair` as the explicit kernel's:
    a fluid neighbour gives -c_ij off the diagonal and c_ij on it; a boundary particle with
    its own velocity (mirror_max = 0) gives c_ij on the diagonal and c_ij v_j on the right;
    a mirrored one (velocity -min(d_j/d_i, mirror_max) v_i, viscosity eta_i) gives c_ij s on
    the diagonal, s = 1 + min(d_j/d_i, mirror_max)."""
    dim = pairs.rij.shape[2]
    for i in prange(n_fluid):
        e0 = indptr[i]
        e = e0 + 1
        d = 1.0
        b0 = v_fluid[i, 0]
        b1 = v_fluid[i, 1] if dim > 1 else 0.0
        b2 = v_fluid[i, 2] if dim > 2 else 0.0
        for n in range(pairs.count[i]):
            j, c, s = viscous_pair(pairs, mass, rho, eta, eta2, wall_distance, mirror_max,
                                   logarithmic, n_fluid, i, n)
            c = -dt * c
            if j < n_fluid:
                d += c
                indices[e] = j
                values[e, 0] = -c
                e += 1
            elif s > 0.0:
                d += c * s
            else:
                d += c
                b0 += c * v[j, 0]
                b1 += c * v[j, 1] if dim > 1 else 0.0
                b2 += c * v[j, 2] if dim > 2 else 0.0
        indices[e0] = i
        values[e0, 0] = d
        mi = mass[i]
        for k in range(e0, e):
            values[k, 0] *= mi
        rhs[i, 0] = mi * b0
        if dim > 1:
            rhs[i, 1] = mi * b1
        if dim > 2:
            rhs[i, 2] = mi * b2


@njit(cache=True, parallel=True)
def _predict(v, forcing, dt, n, out):
    for i in prange(n):
        for k in range(v.shape[1]):
            out[i, k] = v[i, k] + dt * forcing[i, k]


@njit(cache=True, parallel=True)
def _add_increment(v, solution, predicted, n):
    for i in prange(n):
        for k in range(v.shape[1]):
            v[i, k] += solution[i, k] - predicted[i, k]


@njit(cache=True, parallel=True)
def _column(a, k, n, out):
    for i in prange(n):
        out[i] = a[i, k]


@njit(cache=True, parallel=True)
def _set_column(a, k, n, x):
    for i in prange(n):
        a[i, k] = x[i]


class BackwardEulerViscosity:
    """The work arrays and the solve of one backward-Euler viscous step on ``n_fluid`` fluid
    particles in ``dim`` dimensions, reused from step to step (the matrix grows, rarely, when
    the particles gain neighbours)."""

    def __init__(self, n_fluid: int, dim: int):
        self.nf, self.dim = n_fluid, dim
        # room for the diagonal and about a lattice's fluid neighbours; grown on demand
        self.A = BlockRows(n_fluid, n_fluid, 1, n_fluid * (1 + 8 * dim))
        self.solver = CGSolver(n_fluid)
        self.rhs = np.zeros((n_fluid, dim))
        self.predicted = np.zeros((n_fluid, dim))
        self.solution = np.zeros((n_fluid, dim))
        self.b = np.zeros(n_fluid)
        self.x = np.zeros(n_fluid)
        self.mask = np.ones(n_fluid, dtype=np.int8)

    def __call__(self, pairs, mass, rho, velocity, forcing, eta, eta2, wall_distance,
                 mirror_max, logarithmic, dt, rtol, max_iter):
        """Add to the fluid rows of ``velocity`` v [m/s] the viscous increment u - v~ of
        (I - dt L_eta) u = v~ = v + dt ``forcing`` (n_fluid, dim) [m/s^2]; ``eta`` [Pa s],
        ``eta2`` [m^2], ``wall_distance`` [m] (read with ``mirror_max > 0`` only),
        ``logarithmic`` the pair mean of eta, ``dt`` [s]. Returns (iterations summed over the
        components, largest relative residual)."""
        nf, A = self.nf, self.A
        _predict(velocity, forcing, dt, nf, self.predicted)
        _row_sizes(pairs.count, pairs.index, nf, A.indptr)
        _prefix(A.indptr)
        A.reserve(int(A.indptr[nf]))
        _assemble_viscous_matrix(pairs, mass, rho, self.predicted, velocity, eta, eta2,
                                 wall_distance, mirror_max, logarithmic, nf, dt, A.indptr,
                                 A.indices, A.values, self.rhs)
        iterations, worst = 0, 0.0
        for k in range(self.dim):
            _column(self.rhs, k, nf, self.b)
            _column(self.predicted, k, nf, self.x)   # warm start: v~
            self.mask[:] = 1
            it, res = self.solver.solve(A, self.b, self.x, self.mask, rtol, max_iter)
            iterations += it
            worst = max(worst, res)
            _set_column(self.solution, k, nf, self.x)
        _add_increment(velocity, self.solution, self.predicted, nf)
        return iterations, worst
