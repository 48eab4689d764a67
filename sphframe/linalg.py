"""Sparse linear algebra for implicit steps, compiled with numba: no scipy in the time loop.

The matrices of SPH operators are stored as *block rows*: a matrix ``B`` of ``nr * dim`` rows
and ``nc`` columns whose row block ``r`` (its ``dim`` components, e.g. the pressure gradient at
one particle) has the entries ``e`` in ``indptr[r] .. indptr[r + 1]``, each a column
``indices[e]`` and a ``dim``-vector ``values[e]``. :class:`BlockRows` holds such a matrix in
preallocated arrays that grow (rarely) when a step needs more entries, so assembling it every
step allocates nothing once the run has settled.

:func:`solve_normal` solves the weighted normal equations ``B^T W B x = c`` (a discrete
least-squares projection, symmetric positive semi-definite) by conjugate gradients with a
Jacobi preconditioner, or Jacobi plus a coarse-space correction (:mod:`sphframe.coarse`),
warm-started from ``x``. Each iteration reads B once, row by row,
scattering ``w_r B_r^T (B_r x)`` into buffers of fixed row chunks that are added in chunk
order, and every dot product is summed the same way: the solution does not depend on the
thread count. Extra components of an entry are extra rows (a penalty stacked with the
gradient). Columns can be frozen through a mask (fixed at zero, e.g. Dirichlet pressures),
and a column with no entries is frozen automatically, so the system of a splash never
becomes singular through an isolated particle.

What runs every iteration runs in parallel; what runs once a solve (inverting the
diagonal, freezing columns) is serial: it takes microseconds, and a ``parallel=True`` kernel
costs numba 0.3-0.6 s more to compile on a cold cache (docs/performance.md, "Cold start").
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .coarse import CoarseSpace, coarse_add
from .reductions import CHUNKS, chunk_sum, longest_row, ordered_sum  # noqa: F401 (public)


class BlockRows:
    """A block-row sparse matrix (see the module docstring) in arrays that are reused.

    ``nr`` row blocks, ``nc`` columns, ``dim`` components per entry; ``capacity`` entries
    (grown by :meth:`reserve`). The solvers read it row by row only, so there is no
    column-major copy to keep.
    """

    def __init__(self, nr: int, nc: int, dim: int, capacity: int):
        self.nr, self.nc, self.dim = nr, nc, dim
        self.indptr = np.zeros(nr + 1, dtype=np.int64)
        self._alloc(max(int(capacity), 1))

    def _alloc(self, cap):
        self.indices = np.zeros(cap, dtype=np.int64)
        self.values = np.zeros((cap, self.dim))

    @property
    def capacity(self) -> int:
        return self.indices.shape[0]

    def reserve(self, nnz: int) -> None:
        """Make room for ``nnz`` entries (grows by 25 % head room; contents are lost)."""
        if nnz > self.capacity:
            self._alloc(int(nnz * 1.25) + 16)


@njit(cache=True)
def _chunk_bands(indptr, indices, nc, chunks, lo, hi):
    """Columns [lo[k], hi[k]) that the rows of chunk k touch (particles sorted by cell keep
    them a narrow band, so the per-chunk buffers are cleared and summed only there)."""
    nr = indptr.shape[0] - 1
    for k in range(chunks):
        a = nc
        b = 0
        for e in range(indptr[k * nr // chunks], indptr[(k + 1) * nr // chunks]):
            c = indices[e]
            a = min(a, c)
            b = max(b, c + 1)
        lo[k] = a
        hi[k] = max(a, b)


@njit(cache=True, parallel=True)
def _gather_chunks(lo, hi, buf, mask, x, out, part):
    """out[c] = mask[c] sum_k buf[k, c] over the chunks whose band holds c, in chunk order;
    returns x . out (summed per fixed chunk, then in chunk order)."""
    nc = out.shape[0]
    chunks = lo.shape[0]
    for m in prange(chunks):
        s = 0.0
        for c in range(m * nc // chunks, (m + 1) * nc // chunks):
            v = 0.0
            if mask[c] != 0:
                for k in range(chunks):
                    if lo[k] <= c and c < hi[k]:
                        v += buf[k, c]
            out[c] = v
            s += x[c] * v
        part[m, 0] = s
    return ordered_sum(part[:, 0])


@njit(cache=True, parallel=True)
def _scatter_normal(indptr, indices, values, weight, x, lo, hi, buf):
    """buf[k] = the part of B^T W B x from chunk k's rows, in one pass over B: each row's
    y_r = B_r x is formed and at once scattered back as w_r B_r^T y_r."""
    nr = indptr.shape[0] - 1
    nk = values.shape[1]
    chunks = lo.shape[0]
    for k in prange(chunks):
        for c in range(lo[k], hi[k]):
            buf[k, c] = 0.0
        for r in range(k * nr // chunks, (k + 1) * nr // chunks):
            y0 = y1 = y2 = y3 = 0.0
            for e in range(indptr[r], indptr[r + 1]):
                xc = x[indices[e]]
                y0 += values[e, 0] * xc
                if nk > 1:
                    y1 += values[e, 1] * xc
                if nk > 2:
                    y2 += values[e, 2] * xc
                if nk > 3:
                    y3 += values[e, 3] * xc
            w = weight[r]
            y0 *= w
            y1 *= w
            y2 *= w
            y3 *= w
            for e in range(indptr[r], indptr[r + 1]):
                d = values[e, 0] * y0
                if nk > 1:
                    d += values[e, 1] * y1
                if nk > 2:
                    d += values[e, 2] * y2
                if nk > 3:
                    d += values[e, 3] * y3
                buf[k, indices[e]] += d


@njit(cache=True, parallel=True)
def _scatter_transpose(indptr, indices, values, weight, y, square, lo, hi, buf):
    """buf[k] = chunk k's part of B^T W y (y: (nr, components)), or with ``square`` of
    diag(B^T W B) (y unused): the two one-off sums of a solve."""
    nr = indptr.shape[0] - 1
    nk = values.shape[1]
    chunks = lo.shape[0]
    for k in prange(chunks):
        for c in range(lo[k], hi[k]):
            buf[k, c] = 0.0
        for r in range(k * nr // chunks, (k + 1) * nr // chunks):
            w = weight[r]
            for e in range(indptr[r], indptr[r + 1]):
                d = 0.0
                for m in range(nk):
                    d += values[e, m] * (values[e, m] if square else y[r, m])
                buf[k, indices[e]] += w * d


@njit(cache=True)
def _invert_diagonal(diag, mask):
    """Jacobi preconditioner; a column without entries is frozen (the system of a splash
    never turns singular through an isolated particle)."""
    for c in range(diag.shape[0]):
        if diag[c] > 0.0 and mask[c] != 0:
            diag[c] = 1.0 / diag[c]
        else:
            diag[c] = 0.0
            mask[c] = 0


@njit(cache=True, parallel=True)
def _dot(a, b, part):
    """a . b, summed per fixed chunk and then in chunk order (thread-count independent);
    part: (CHUNKS, 2) work array."""
    n = a.shape[0]
    for m in prange(CHUNKS):
        s = 0.0
        for i in range(m * n // CHUNKS, (m + 1) * n // CHUNKS):
            s += a[i] * b[i]
        part[m, 0] = s
    return ordered_sum(part[:, 0])


@njit(cache=True, parallel=True)
def _step(x, r, p, q, dinv, z, alpha, part):
    """x += alpha p, r -= alpha q, z = M^-1 r; returns (r . r, r . z), summed as in _dot."""
    n = x.shape[0]
    for m in prange(CHUNKS):
        rr = 0.0
        rz = 0.0
        for i in range(m * n // CHUNKS, (m + 1) * n // CHUNKS):
            x[i] += alpha * p[i]
            ri = r[i] - alpha * q[i]
            r[i] = ri
            zi = dinv[i] * ri
            z[i] = zi
            rr += ri * ri
            rz += ri * zi
        part[m, 0] = rr
        part[m, 1] = rz
    return ordered_sum(part[:, 0]), ordered_sum(part[:, 1])


@njit(cache=True, parallel=True)
def _direction(p, z, beta):
    for i in prange(p.shape[0]):
        p[i] = z[i] + beta * p[i]


@njit(cache=True)
def _freeze(x, mask):
    for i in range(x.shape[0]):
        if mask[i] == 0:
            x[i] = 0.0


@njit(cache=True)
def _precondition(r, z, mask, part, groups, ng, first, env_ptr, env, alive, y, rz):
    """With a coarse space (ng > 0): z = D^-1 r (already in z) plus its coarse correction;
    returns r . z. Without one, returns ``rz`` (from the fused _step) unchanged."""
    if ng == 0:
        return rz
    return coarse_add(r, groups, mask, ng, first, env_ptr, env, alive, y, z)


@njit(cache=True)
def _pcg_normal(indptr, indices, values, weight, c, x, mask, rtol, max_iter, lo, hi, buf, part,
                dinv, r, z, p, q, groups, ng, first, env_ptr, env, alive, y):
    _chunk_bands(indptr, indices, c.shape[0], lo.shape[0], lo, hi)
    _scatter_transpose(indptr, indices, values, weight, values, True, lo, hi, buf)
    _gather_chunks(lo, hi, buf, mask, dinv, dinv, part)
    _invert_diagonal(dinv, mask)
    _freeze(x, mask)
    _freeze(c, mask)
    cnorm = math.sqrt(_dot(c, c, part))
    if cnorm == 0.0:
        for i in range(x.shape[0]):
            x[i] = 0.0
        return 0, 0.0
    _scatter_normal(indptr, indices, values, weight, x, lo, hi, buf)
    _gather_chunks(lo, hi, buf, mask, x, q, part)
    for i in range(r.shape[0]):
        r[i] = c[i] - q[i]
        p[i] = 0.0
    rr, rz = _step(x, r, p, q, dinv, z, 0.0, part)
    rz = _precondition(r, z, mask, part, groups, ng, first, env_ptr, env, alive, y, rz)
    res = math.sqrt(rr) / cnorm
    if res <= rtol:
        return 0, res
    for i in range(p.shape[0]):  # (not p[:] = z: its shape check compiles error formatting)
        p[i] = z[i]
    it = 0
    while it < max_iter:
        it += 1
        _scatter_normal(indptr, indices, values, weight, p, lo, hi, buf)
        pq = _gather_chunks(lo, hi, buf, mask, p, q, part)
        if not pq > 0.0:  # p in the null space (or NaN): nothing more to gain
            break
        alpha = rz / pq
        rr, rz_new = _step(x, r, p, q, dinv, z, alpha, part)
        res = math.sqrt(rr) / cnorm
        if res <= rtol:
            break
        rz_new = _precondition(r, z, mask, part, groups, ng, first, env_ptr, env, alive, y,
                               rz_new)
        _direction(p, z, rz_new / rz)
        rz = rz_new
    return it, res


class NormalSolver:
    """Work arrays for :func:`solve_normal` on ``nc`` unknowns (``nr`` and ``dim`` are the
    row blocks and components of the matrices it will see; kept for the caller's checks)."""

    def __init__(self, nr: int, nc: int, dim: int):
        self.nr, self.nc, self.dim = nr, nc, dim
        self.dinv = np.zeros(nc)
        self.r = np.zeros(nc)
        self.z = np.zeros(nc)
        self.p = np.zeros(nc)
        self.q = np.zeros(nc)
        self.lo = np.zeros(CHUNKS, dtype=np.int64)
        self.hi = np.zeros(CHUNKS, dtype=np.int64)
        self.buf = np.zeros((CHUNKS, nc))
        self.part = np.zeros((CHUNKS, 2))
        self.no_coarse = CoarseSpace(1)

    def solve(self, B: BlockRows, weight, c, x, mask, rtol: float, max_iter: int,
              coarse: CoarseSpace | None = None):
        """Solve ``B^T W B x = c`` in place (see :func:`solve_normal`)."""
        return solve_normal(B, weight, c, x, mask, rtol, max_iter, self, coarse)

    def rhs(self, B: BlockRows, weight, y, mask, out) -> None:
        """``out = mask * B^T W y`` (y: (nr, components)), e.g. the right-hand side."""
        _chunk_bands(B.indptr, B.indices, out.shape[0], CHUNKS, self.lo, self.hi)
        _scatter_transpose(B.indptr, B.indices, B.values, weight, y, False, self.lo, self.hi,
                           self.buf)
        _gather_chunks(self.lo, self.hi, self.buf, mask, out, out, self.part)


def solve_normal(B: BlockRows, weight, c, x, mask, rtol: float, max_iter: int,
                 work: NormalSolver, coarse: CoarseSpace | None = None):
    """Preconditioned conjugate gradients on the normal equations ``B^T W B x = c``, from
    ``x`` (a warm start).

    ``B`` a :class:`BlockRows` (up to 4 components per entry; extra components are extra
    rows, e.g. a penalty, stacked with the block); ``weight`` (nr,) the row weights W (e.g.
    particle masses) [any units]; ``c`` (nc,) the right-hand side (modified: zeroed on frozen
    columns); ``mask`` (nc,) int8, 1 for unknowns and 0 for columns fixed at zero (set to 0
    here also for columns with no entries in B). Each iteration reads B once: the product
    ``B^T (W (B p))`` is formed row by row and scattered into per-chunk buffers summed in a
    fixed order, so no transposed copy is needed and the result does not depend on the thread
    count. Stops when ``|c - A x| <= rtol |c|`` (relative residual) or after ``max_iter``
    iterations. Returns ``(iterations, residual)``; the caller decides what a residual above
    ``rtol`` means.

    With ``coarse`` (a :class:`sphframe.coarse.CoarseSpace` built for this B and mask) the
    preconditioner is two-level: Jacobi plus an exact coarse-space correction, and the
    iterations no longer grow with the resolution as fast.
    """
    if B.values.shape[1] > 4:
        raise ValueError("solve_normal handles at most 4 components per entry")
    k = coarse if coarse is not None else work.no_coarse   # no_coarse: ng = 0, Jacobi alone
    return _pcg_normal(B.indptr, B.indices, B.values, weight, c, x, mask, float(rtol),
                       int(max_iter), work.lo, work.hi, work.buf, work.part, work.dinv,
                       work.r, work.z, work.p, work.q, k.groups, k.ng, k.first, k.env_ptr,
                       k.env, k.alive, k.y)


@njit(cache=True, parallel=True)
def _csr_matvec(indptr, indices, values, mask, x, out):
    """out[r] = mask[r] sum_e values[e, 0] x[indices[e]] (a scalar BlockRows)."""
    for r in prange(indptr.shape[0] - 1):
        s = 0.0
        if mask[r] != 0:
            for e in range(indptr[r], indptr[r + 1]):
                s += values[e, 0] * x[indices[e]]
        out[r] = s


@njit(cache=True, parallel=True)
def _csr_diagonal(indptr, indices, values, mask, dinv):
    """Jacobi preconditioner of a square scalar BlockRows; a row with a zero diagonal is
    frozen."""
    for r in prange(indptr.shape[0] - 1):
        d = 0.0
        for e in range(indptr[r], indptr[r + 1]):
            if indices[e] == r:
                d += values[e, 0]
        if d != 0.0 and mask[r] != 0:
            dinv[r] = 1.0 / d
        else:
            dinv[r] = 0.0
            mask[r] = 0


@njit(cache=True, parallel=True)
def _scale(a, x, out):
    for i in prange(x.shape[0]):
        out[i] = a[i] * x[i]


@njit(cache=True, parallel=True)
def _combine(out, a, x, b, y):
    """out = a x + b y (elementwise scalars a, b)."""
    for i in prange(out.shape[0]):
        out[i] = a * x[i] + b * y[i]


@njit(cache=True, parallel=True)
def _bicg_direction(p, r, v, beta, omega):
    for i in prange(p.shape[0]):
        p[i] = r[i] + beta * (p[i] - omega * v[i])


@njit(cache=True, parallel=True)
def _bicg_update(x, r, s, t, ph, sh, alpha, omega):
    for i in prange(x.shape[0]):
        x[i] += alpha * ph[i] + omega * sh[i]
        r[i] = s[i] - omega * t[i]


@njit(cache=True)
def _square_start(indptr, indices, values, b, x, mask, part, dinv, r, work):
    """The start of a square solve: the Jacobi diagonal, frozen unknowns, r = b - A x.
    Returns (|b|, |r| / |b|); with b = 0, x = 0 and (0, 0)."""
    _csr_diagonal(indptr, indices, values, mask, dinv)
    _freeze(x, mask)
    _freeze(b, mask)
    bnorm = math.sqrt(_dot(b, b, part))
    if bnorm == 0.0:
        for i in range(x.shape[0]):
            x[i] = 0.0
        return 0.0, 0.0
    _csr_matvec(indptr, indices, values, mask, x, work)
    _combine(r, 1.0, b, -1.0, work)
    return bnorm, math.sqrt(_dot(r, r, part)) / bnorm


@njit(cache=True)
def _bicgstab(indptr, indices, values, b, x, mask, rtol, max_iter, part, dinv, r, rhat, p, ph,
              v, s, sh, t):
    bnorm, res = _square_start(indptr, indices, values, b, x, mask, part, dinv, r, v)
    if res <= rtol:
        return 0, res
    for i in range(r.shape[0]):
        rhat[i] = r[i]
        p[i] = 0.0
        v[i] = 0.0
    rho_old = alpha = omega = 1.0
    it = 0
    while it < max_iter:
        it += 1
        rho = _dot(rhat, r, part)
        if rho == 0.0 or not math.isfinite(rho):  # breakdown: report the residual reached
            break
        _bicg_direction(p, r, v, (rho / rho_old) * (alpha / omega), omega)
        _scale(dinv, p, ph)
        _csr_matvec(indptr, indices, values, mask, ph, v)
        alpha = rho / _dot(rhat, v, part)
        _combine(s, 1.0, r, -alpha, v)
        res = math.sqrt(_dot(s, s, part)) / bnorm
        if res <= rtol:
            _combine(x, 1.0, x, alpha, ph)
            break
        _scale(dinv, s, sh)
        _csr_matvec(indptr, indices, values, mask, sh, t)
        tt = _dot(t, t, part)
        omega = _dot(t, s, part) / tt if tt > 0.0 else 0.0
        _bicg_update(x, r, s, t, ph, sh, alpha, omega)
        res = math.sqrt(_dot(r, r, part)) / bnorm
        if res <= rtol or omega == 0.0:
            break
        rho_old = rho
    return it, res


class BiCGStabSolver:
    """Jacobi-preconditioned BiCGSTAB for a square, non-symmetric scalar :class:`BlockRows`
    system ``A x = b`` on ``n`` unknowns, with work arrays that are reused from solve to solve.
    Every dot product is summed per fixed chunk, so the result does not depend on the thread
    count."""

    def __init__(self, n: int):
        self.part = np.zeros((CHUNKS, 2))
        (self.dinv, self.r, self.rhat, self.p, self.ph, self.v, self.s, self.sh,
         self.t) = (np.zeros(n) for _ in range(9))

    def solve(self, A: BlockRows, b, x, mask, rtol: float, max_iter: int):
        """Solve ``A x = b`` in place from ``x`` (a warm start). ``mask`` (n,) int8: 1 for
        unknowns, 0 for unknowns fixed at zero (their rows and columns drop out; a row with
        a zero diagonal is frozen too); ``b`` is zeroed on them. Stops at
        ``|b - A x| <= rtol |b|`` or after ``max_iter`` iterations; returns
        ``(iterations, relative residual)``."""
        if A.values.shape[1] != 1:
            raise ValueError("BiCGStabSolver needs a scalar BlockRows (dim = 1)")
        return _bicgstab(A.indptr, A.indices, A.values, b, x, mask, float(rtol), int(max_iter),
                         self.part, self.dinv, self.r, self.rhat, self.p, self.ph, self.v,
                         self.s, self.sh, self.t)


@njit(cache=True)
def _pcg_csr(indptr, indices, values, b, x, mask, rtol, max_iter, part, dinv, r, z, p, q):
    bnorm, res = _square_start(indptr, indices, values, b, x, mask, part, dinv, r, q)
    if res <= rtol:
        return 0, res
    _scale(dinv, r, z)
    rz = _dot(r, z, part)
    for i in range(p.shape[0]):
        p[i] = z[i]
    it = 0
    while it < max_iter:
        it += 1
        _csr_matvec(indptr, indices, values, mask, p, q)
        pq = _dot(p, q, part)
        if not pq > 0.0:   # not positive definite on this direction: report the residual
            break
        rr, rz_new = _step(x, r, p, q, dinv, z, rz / pq, part)
        res = math.sqrt(rr) / bnorm
        if res <= rtol:
            break
        _direction(p, z, rz_new / rz)
        rz = rz_new
    return it, res


class CGSolver:
    """Jacobi-preconditioned conjugate gradients for a square, symmetric positive-definite
    scalar :class:`BlockRows` system ``A x = b`` on ``n`` unknowns (one matrix product an
    iteration, half BiCGSTAB's), with work arrays reused from solve to solve. Every dot
    product is summed per fixed chunk, so the result does not depend on the thread count."""

    def __init__(self, n: int):
        self.part = np.zeros((CHUNKS, 2))
        self.dinv, self.r, self.z, self.p, self.q = (np.zeros(n) for _ in range(5))

    def solve(self, A: BlockRows, b, x, mask, rtol: float, max_iter: int):
        """Solve ``A x = b`` in place from ``x`` (a warm start); ``mask`` and the stopping
        rule as :meth:`BiCGStabSolver.solve`. Returns ``(iterations, relative residual)``."""
        if A.values.shape[1] != 1:
            raise ValueError("CGSolver needs a scalar BlockRows (dim = 1)")
        return _pcg_csr(A.indptr, A.indices, A.values, b, x, mask, float(rtol), int(max_iter),
                        self.part, self.dinv, self.r, self.z, self.p, self.q)
