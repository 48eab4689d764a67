"""Sparse linear algebra for implicit steps, compiled with numba: no scipy in the time loop.

The matrices of SPH operators are stored as *block rows*: a matrix ``B`` of ``nr * dim`` rows
and ``nc`` columns whose row block ``r`` (its ``dim`` components, e.g. the pressure gradient at
one particle) has the entries ``e`` in ``indptr[r] .. indptr[r + 1]``, each a column
``indices[e]`` and a ``dim``-vector ``values[e]``. :class:`BlockRows` holds such a matrix in
preallocated arrays that grow (rarely) when a step needs more entries, so assembling it every
step allocates nothing once the run has settled.

:func:`solve_normal` solves the weighted normal equations ``B^T W B x = c`` (a discrete
least-squares projection, symmetric positive semi-definite) by conjugate gradients with a
Jacobi preconditioner, warm-started from ``x``. Columns can be frozen through a mask (fixed at
zero, e.g. Dirichlet pressures), and a column with no entries is frozen automatically, so the
system of a splash never becomes singular through an isolated particle.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


class BlockRows:
    """A block-row sparse matrix (see the module docstring) in arrays that are reused.

    ``nr`` row blocks, ``nc`` columns, ``dim`` components per entry; ``capacity`` entries
    (grown by :meth:`reserve`). After assembly, :meth:`transpose` fills the column-major copy
    (``t_indptr``, ``t_rows``, ``t_values``) that :func:`solve_normal` gathers from.
    """

    def __init__(self, nr: int, nc: int, dim: int, capacity: int):
        self.nr, self.nc, self.dim = nr, nc, dim
        self.indptr = np.zeros(nr + 1, dtype=np.int64)
        self.t_indptr = np.zeros(nc + 1, dtype=np.int64)
        self._cursor = np.zeros(nc, dtype=np.int64)
        self._alloc(max(int(capacity), 1))

    def _alloc(self, cap):
        self.indices = np.zeros(cap, dtype=np.int64)
        self.values = np.zeros((cap, self.dim))
        self.t_rows = np.zeros(cap, dtype=np.int64)
        self.t_values = np.zeros((cap, self.dim))

    @property
    def capacity(self) -> int:
        return self.indices.shape[0]

    def reserve(self, nnz: int) -> None:
        """Make room for ``nnz`` entries (grows by 25 % head room; contents are lost)."""
        if nnz > self.capacity:
            self._alloc(int(nnz * 1.25) + 16)

    def transpose(self) -> None:
        """Fill the column-major copy from the row-major entries."""
        _transpose(self.indptr, self.indices, self.values, self.nc, self.t_indptr,
                   self._cursor, self.t_rows, self.t_values)


@njit(cache=True)
def _transpose(indptr, indices, values, nc, t_indptr, cursor, t_rows, t_values):
    nr = indptr.shape[0] - 1
    dim = values.shape[1]
    t_indptr[:] = 0
    for e in range(indptr[nr]):
        t_indptr[indices[e] + 1] += 1
    for c in range(nc):
        t_indptr[c + 1] += t_indptr[c]
    for c in range(nc):
        cursor[c] = t_indptr[c]
    for r in range(nr):  # rows in order: each column's entries stay sorted by row
        for e in range(indptr[r], indptr[r + 1]):
            c = indices[e]
            s = cursor[c]
            t_rows[s] = r
            for k in range(dim):
                t_values[s, k] = values[e, k]
            cursor[c] = s + 1


@njit(cache=True, parallel=True)
def block_matvec(indptr, indices, values, x, out):
    """``out[r] = sum_e values[e] x[indices[e]]`` over row block r (out: (nr, dim))."""
    nr = indptr.shape[0] - 1
    dim = values.shape[1]
    for r in prange(nr):
        s0 = s1 = s2 = 0.0
        for e in range(indptr[r], indptr[r + 1]):
            xc = x[indices[e]]
            s0 += values[e, 0] * xc
            if dim > 1:
                s1 += values[e, 1] * xc
            if dim > 2:
                s2 += values[e, 2] * xc
        out[r, 0] = s0
        if dim > 1:
            out[r, 1] = s1
        if dim > 2:
            out[r, 2] = s2


@njit(cache=True, parallel=True)
def block_rmatvec(t_indptr, t_rows, t_values, weight, y, mask, out):
    """``out[c] = mask[c] sum_e weight[r] values[e] . y[r]`` over column c's entries (the
    weighted transpose product ``B^T W y``; y: (nr, dim))."""
    nc = t_indptr.shape[0] - 1
    dim = t_values.shape[1]
    for c in prange(nc):
        if mask[c] == 0:
            out[c] = 0.0
            continue
        s = 0.0
        for e in range(t_indptr[c], t_indptr[c + 1]):
            r = t_rows[e]
            d = t_values[e, 0] * y[r, 0]
            if dim > 1:
                d += t_values[e, 1] * y[r, 1]
            if dim > 2:
                d += t_values[e, 2] * y[r, 2]
            s += weight[r] * d
        out[c] = s


@njit(cache=True, parallel=True)
def _normal_diagonal(t_indptr, t_values, t_rows, weight, u_indptr, u_values, u_rows, u_weight,
                     mask, diag):
    """Jacobi preconditioner: the diagonal of B^T W B + D^T W2 D; columns without entries in
    B are frozen."""
    nc = t_indptr.shape[0] - 1
    dim = t_values.shape[1]
    for c in prange(nc):
        s = 0.0
        for e in range(t_indptr[c], t_indptr[c + 1]):
            v2 = 0.0
            for k in range(dim):
                v2 += t_values[e, k] * t_values[e, k]
            s += weight[t_rows[e]] * v2
        if s > 0.0 and mask[c] != 0:
            if c < u_indptr.shape[0] - 1:
                for e in range(u_indptr[c], u_indptr[c + 1]):
                    s += u_weight[u_rows[e]] * u_values[e, 0] * u_values[e, 0]
            diag[c] = 1.0 / s
        else:
            diag[c] = 0.0
            mask[c] = 0


@njit(cache=True)
def _apply(indptr, indices, values, t_indptr, t_rows, t_values, weight, u_ptr, u_idx, u_val,
           u_tptr, u_trows, u_tval, u_weight, mask, x, y, yu, out, tmp):
    """out = B^T W B x + D^T W2 D x (D may have no rows)."""
    block_matvec(indptr, indices, values, x, y)
    block_rmatvec(t_indptr, t_rows, t_values, weight, y, mask, out)
    if u_ptr.shape[0] > 1:
        block_matvec(u_ptr, u_idx, u_val, x, yu)
        block_rmatvec(u_tptr, u_trows, u_tval, u_weight, yu, mask, tmp)
        for i in range(out.shape[0]):
            out[i] += tmp[i]


@njit(cache=True, parallel=True)
def _dot(a, b):
    s = 0.0
    for i in prange(a.shape[0]):
        s += a[i] * b[i]
    return s


@njit(cache=True, parallel=True)
def _precondition(dinv, r, z):
    s = 0.0
    for i in prange(r.shape[0]):
        z[i] = dinv[i] * r[i]
        s += r[i] * z[i]
    return s


@njit(cache=True, parallel=True)
def _update(x, r, p, q, alpha):
    s = 0.0
    for i in prange(x.shape[0]):
        x[i] += alpha * p[i]
        r[i] -= alpha * q[i]
        s += r[i] * r[i]
    return s


@njit(cache=True, parallel=True)
def _direction(p, z, beta):
    for i in prange(p.shape[0]):
        p[i] = z[i] + beta * p[i]


@njit(cache=True, parallel=True)
def _freeze(x, mask):
    for i in prange(x.shape[0]):
        if mask[i] == 0:
            x[i] = 0.0


@njit(cache=True)
def _pcg_normal(indptr, indices, values, t_indptr, t_rows, t_values, weight, u_ptr, u_idx,
                u_val, u_tptr, u_trows, u_tval, u_weight, c, x, mask, rtol, max_iter, dinv, r, z,
                p, q, y, yu, tmp):
    _normal_diagonal(t_indptr, t_values, t_rows, weight, u_tptr, u_tval, u_trows, u_weight,
                     mask, dinv)
    _freeze(x, mask)
    _freeze(c, mask)
    cnorm = math.sqrt(_dot(c, c))
    if cnorm == 0.0:
        x[:] = 0.0
        return 0, 0.0
    _apply(indptr, indices, values, t_indptr, t_rows, t_values, weight, u_ptr, u_idx, u_val,
           u_tptr, u_trows, u_tval, u_weight, mask, x, y, yu, q, tmp)
    rr = 0.0
    for i in range(r.shape[0]):
        r[i] = c[i] - q[i]
        rr += r[i] * r[i]
    res = math.sqrt(rr) / cnorm
    if res <= rtol:
        return 0, res
    rz = _precondition(dinv, r, z)
    p[:] = z
    it = 0
    while it < max_iter:
        it += 1
        _apply(indptr, indices, values, t_indptr, t_rows, t_values, weight, u_ptr, u_idx,
               u_val, u_tptr, u_trows, u_tval, u_weight, mask, p, y, yu, q, tmp)
        pq = _dot(p, q)
        if not pq > 0.0:  # p in the null space (or NaN): nothing more to gain
            break
        alpha = rz / pq
        rr = _update(x, r, p, q, alpha)
        res = math.sqrt(rr) / cnorm
        if res <= rtol:
            break
        rz_new = _precondition(dinv, r, z)
        _direction(p, z, rz_new / rz)
        rz = rz_new
    return it, res


class NormalSolver:
    """Work arrays for :func:`solve_normal` on ``nc`` unknowns, ``nr`` row blocks of B and
    ``nu`` scalar rows of the penalty D (0: none)."""

    def __init__(self, nr: int, nc: int, dim: int, nu: int = 0):
        self.dinv = np.zeros(nc)
        self.r = np.zeros(nc)
        self.z = np.zeros(nc)
        self.p = np.zeros(nc)
        self.q = np.zeros(nc)
        self.tmp = np.zeros(nc)
        self.y = np.zeros((nr, dim))
        self.yu = np.zeros((max(nu, 1), 1))
        self._none = BlockRows(0, nc, 1, 1)
        self._no_weight = np.zeros(1)

    def solve(self, B: BlockRows, weight, c, x, mask, rtol: float, max_iter: int,
              D: BlockRows | None = None, d_weight=None):
        """Solve ``(B^T W B + D^T W2 D) x = c`` in place (see :func:`solve_normal`)."""
        return solve_normal(B, weight, c, x, mask, rtol, max_iter, self, D, d_weight)


def solve_normal(B: BlockRows, weight, c, x, mask, rtol: float, max_iter: int,
                 work: NormalSolver, D: BlockRows | None = None, d_weight=None):
    """Preconditioned conjugate gradients on ``(B^T W B + D^T W2 D) x = c``, from ``x``.

    ``B`` a :class:`BlockRows` with its transpose filled; ``weight`` (nr,) the row weights W
    (e.g. particle masses) [any units]; ``D`` an optional scalar (dim 1) :class:`BlockRows`
    over the same columns with row weights ``d_weight``, a positive semi-definite penalty
    (e.g. on grid-scale oscillations); ``c`` (nc,) the right-hand side (modified: zeroed on
    frozen columns); ``mask`` (nc,) int8, 1 for unknowns and 0 for columns fixed at zero (set
    to 0 here also for columns with no entries in B). Stops when ``|c - A x| <= rtol |c|``
    (relative residual) or after ``max_iter`` iterations. Returns ``(iterations, residual)``;
    the caller decides what a residual above ``rtol`` means.
    """
    if D is None:
        D, d_weight = work._none, work._no_weight
    return _pcg_normal(B.indptr, B.indices, B.values, B.t_indptr, B.t_rows, B.t_values,
                       weight, D.indptr, D.indices, D.values, D.t_indptr, D.t_rows, D.t_values,
                       d_weight, c, x, mask, float(rtol), int(max_iter), work.dinv, work.r,
                       work.z, work.p, work.q, work.y, work.yu, work.tmp)
