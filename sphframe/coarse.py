"""A coarse-space correction for the conjugate gradients of :mod:`sphframe.linalg`.

Jacobi-preconditioned CG on a pressure system needs iterations that grow with the resolution:
the smooth, long-wave part of the error is what point Jacobi cannot see. The remedy used here
is the simplest two-level one, additive coarse correction with piecewise-constant aggregates::

    z = D^-1 r + P (P^T A P)^-1 P^T r

``P`` sums the unknowns of one *group* (the particles in one square cell of side
``cell_m``, :func:`geometric_groups`), so ``P^T A P`` is a small sparse SPD matrix, one row per
group. For the normal equations ``A = B^T W B`` of :func:`sphframe.linalg.solve_normal` it is
assembled as ``(B P)^T W (B P)`` in one pass over B. Groups are numbered cell column by cell
column, so it has a narrow *envelope* (a row's first non-zero is at most a few cell columns
back), and it is factorised each step by an envelope Cholesky: exact, cheap (groups are ~16
unknowns each), no fill outside the envelope. A group that no fixed pressure holds (a
droplet whose members' gradients cancel to round-off, or a pivot that vanishes) is dropped
from the coarse space; the preconditioner stays symmetric positive definite, as CG needs.

The set-up's two passes over B (the envelope and the assembly) run in parallel over fixed row
chunks, each into its own buffer, and the chunks are added in chunk order; the factorisation
and the correction applied in each iteration are serial. Either way the results do not depend
on the thread count. Arrays are
preallocated by :class:`CoarseSpace` and grow (rarely) when a step needs more.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .reductions import CHUNKS, longest_row


@njit(cache=True)
def _group_keys(pos, mask, cell, keys):
    """Cell keys (ix * ny + iy) of the unmasked points, -1 for masked; returns (ny, nx * ny)."""
    n = pos.shape[0]
    x0 = y0 = math.inf
    x1 = y1 = -math.inf
    for i in range(n):
        if mask[i] != 0:
            x0 = min(x0, pos[i, 0])
            x1 = max(x1, pos[i, 0])
            y0 = min(y0, pos[i, 1])
            y1 = max(y1, pos[i, 1])
    if x1 < x0:
        for i in range(n):
            keys[i] = -1
        return 1, 0
    nx = int((x1 - x0) / cell) + 1
    ny = int((y1 - y0) / cell) + 1
    for i in range(n):
        if mask[i] != 0:
            keys[i] = int((pos[i, 0] - x0) / cell) * ny + int((pos[i, 1] - y0) / cell)
        else:
            keys[i] = -1
    return ny, nx * ny


@njit(cache=True)
def _number_groups(keys, cell_group, groups):
    """groups[i] = the rank of point i's cell among the occupied cells (key order); returns
    the number of groups. ``cell_group`` (at least the key range) is scratch."""
    n = keys.shape[0]
    for k in range(cell_group.shape[0]):
        cell_group[k] = 0
    for i in range(n):
        if keys[i] >= 0:
            cell_group[keys[i]] = 1
    ng = 0
    for k in range(cell_group.shape[0]):
        if cell_group[k] != 0:
            cell_group[k] = ng
            ng += 1
    for i in range(n):
        groups[i] = cell_group[keys[i]] if keys[i] >= 0 else -1
    return ng


@njit(cache=True, parallel=True)
def _envelope(indptr, indices, groups, mask, ng, first, env_ptr, fbuf, glo, ghi):
    """first[a]: the lowest group coupled with group a through a row of B (a itself at
    most); env_ptr: row a of the envelope starts at env_ptr[a]; [glo[m], ghi[m]]: the groups
    that the rows of row chunk m touch (glo > ghi where none). ``fbuf`` (chunks, ng): each
    chunk's own ``first``, taken together by a minimum (exact in any order). Returns the
    envelope size."""
    nr = indptr.shape[0] - 1
    chunks = fbuf.shape[0]
    for m in prange(chunks):
        for a in range(ng):
            fbuf[m, a] = a
        lo = ng
        hi = -1
        for r in range(m * nr // chunks, (m + 1) * nr // chunks):
            gmin = ng
            for e in range(indptr[r], indptr[r + 1]):
                c = indices[e]
                if mask[c] != 0 and groups[c] >= 0:
                    gmin = min(gmin, groups[c])
                    hi = max(hi, groups[c])
            lo = min(lo, gmin)
            for e in range(indptr[r], indptr[r + 1]):
                c = indices[e]
                if mask[c] != 0 and groups[c] >= 0 and gmin < fbuf[m, groups[c]]:
                    fbuf[m, groups[c]] = gmin
        glo[m] = lo
        ghi[m] = hi
    for a in prange(ng):
        f = a
        for m in range(chunks):
            f = min(f, fbuf[m, a])
        first[a] = f
    total = 0
    for a in range(ng):
        env_ptr[a] = total
        total += a - first[a] + 1
    env_ptr[ng] = total
    return total


@njit(cache=True)
def _chunk_spans(env_ptr, glo, ghi, off):
    """off[m]: where row chunk m's share of the envelope starts in the work buffer (its span
    is the envelope rows glo[m]..ghi[m]); returns the buffer size."""
    total = 0
    for m in range(glo.shape[0]):
        off[m] = total
        if ghi[m] >= glo[m]:
            total += env_ptr[ghi[m] + 1] - env_ptr[glo[m]]
    off[glo.shape[0]] = total
    return total


@njit(cache=True, parallel=True)
def _assemble_coarse_matrix(indptr, indices, values, weight, groups, mask, first, env_ptr, env,
                            sg, sv, scale, glo, ghi, off, cbuf, sbuf):
    """env = the lower envelope of (B P)^T W (B P), row by row (row a: columns first[a]..a);
    scale[a] = the sum of diag(B^T W B) over group a's members (what its diagonal would be if
    its members did not cancel). Each row chunk m adds its rows into its own span of
    ``cbuf`` (from ``off[m]``) and row of ``sbuf``, with its own scratch ``sg[m]``,
    ``sv[m]``; the chunks are then added in chunk order, so the result does not depend on
    the thread count."""
    nr = indptr.shape[0] - 1
    nk = values.shape[1]
    chunks = glo.shape[0]
    ng = scale.shape[0]
    for m in prange(chunks):
        for a in range(ng):
            sbuf[m, a] = 0.0
        if ghi[m] < glo[m]:
            continue
        e0 = env_ptr[glo[m]]
        base0 = off[m] - e0
        for e in range(off[m], off[m + 1]):
            cbuf[e] = 0.0
        for r in range(m * nr // chunks, (m + 1) * nr // chunks):
            n = 0
            for e in range(indptr[r], indptr[r + 1]):
                c = indices[e]
                if mask[c] == 0 or groups[c] < 0:
                    continue
                g = groups[c]
                j = 0
                while j < n and sg[m, j] != g:
                    j += 1
                if j == n:
                    sg[m, n] = g
                    for k in range(nk):
                        sv[m, n, k] = 0.0
                    n += 1
                q = 0.0
                for k in range(nk):
                    sv[m, j, k] += values[e, k]
                    q += values[e, k] * values[e, k]
                sbuf[m, g] += weight[r] * q
            w = weight[r]
            for i in range(n):
                a = sg[m, i]
                base = base0 + env_ptr[a] - first[a]
                for j in range(n):
                    b = sg[m, j]
                    if b <= a:
                        s = 0.0
                        for k in range(nk):
                            s += sv[m, i, k] * sv[m, j, k]
                        cbuf[base + b] += w * s
    for a in prange(ng):
        t = 0.0
        for m in range(chunks):
            t += sbuf[m, a]
        scale[a] = t
        e0, e1 = env_ptr[a], env_ptr[a + 1]
        for e in range(e0, e1):
            env[e] = 0.0
        for m in range(chunks):
            if glo[m] <= a and a <= ghi[m]:
                shift = off[m] - env_ptr[glo[m]]
                for e in range(e0, e1):
                    env[e] += cbuf[shift + e]


@njit(cache=True)
def _factorise(first, env_ptr, env, ng, alive, scale, null_tol, pivot_tol):
    """In-place envelope Cholesky L L^T of the assembled matrix. A group whose diagonal is at
    most ``null_tol`` of its ``scale`` (its members cancel: a constant over it is in the null
    space, up to round-off) or whose pivot falls to ``pivot_tol`` of its diagonal or below (it
    depends on the groups before it) is dropped (alive = 0): it leaves the coarse space, and
    what remains is the exact factor of the other groups' matrix."""
    for i in range(ng):
        fi = first[i]
        bi = env_ptr[i] - fi
        for j in range(fi, i):
            if alive[j] == 0:
                env[bi + j] = 0.0
                continue
            fj = first[j]
            bj = env_ptr[j] - fj
            s = env[bi + j]
            for k in range(max(fi, fj), j):
                s -= env[bi + k] * env[bj + k]
            env[bi + j] = s / env[bj + j]
        d0 = env[bi + i]
        s = d0
        for k in range(fi, i):
            s -= env[bi + k] * env[bi + k]
        if d0 > null_tol * scale[i] and s > pivot_tol * d0:
            env[bi + i] = math.sqrt(s)
            alive[i] = 1
        else:
            alive[i] = 0
            env[bi + i] = 1.0
            for k in range(fi, i):
                env[bi + k] = 0.0


@njit(cache=True)
def coarse_add(r, groups, mask, ng, first, env_ptr, env, alive, y, z):
    """z += P (P^T A P)^-1 P^T r with the factorised envelope (y: ng scratch); returns the
    new r . z (summed serially, in index order)."""
    n = r.shape[0]
    for a in range(ng):
        y[a] = 0.0
    for i in range(n):
        if mask[i] != 0 and groups[i] >= 0:
            y[groups[i]] += r[i]
    for i in range(ng):  # L y' = y
        fi = first[i]
        bi = env_ptr[i] - fi
        if alive[i] == 0:
            y[i] = 0.0
            continue
        s = y[i]
        for k in range(fi, i):
            s -= env[bi + k] * y[k]
        y[i] = s / env[bi + i]
    for i in range(ng - 1, -1, -1):  # L^T x = y'
        fi = first[i]
        bi = env_ptr[i] - fi
        if alive[i] == 0:
            y[i] = 0.0
            continue
        xi = y[i] / env[bi + i]
        y[i] = xi
        for k in range(fi, i):
            y[k] -= env[bi + k] * xi
    rz = 0.0
    for i in range(n):
        if mask[i] != 0 and groups[i] >= 0:
            z[i] += y[groups[i]]
        rz += r[i] * z[i]
    return rz


def geometric_groups(pos, mask, cell_m: float, work: "CoarseSpace") -> int:
    """Number the unmasked points of ``pos`` (n, dim) [m] by the square cell of side
    ``cell_m`` [m] they fall in (in the first two coordinates: in 3-D a group is a column of
    cells along z), cell column by cell column, into ``work.groups``; masked points get -1.
    Returns the number of groups."""
    ny, span = _group_keys(pos, mask, float(cell_m), work.keys)
    if span > work.cell_group.shape[0]:
        work.cell_group = np.zeros(int(span * 1.25) + 16, dtype=np.int64)
    return _number_groups(work.keys, work.cell_group[:span], work.groups)


class CoarseSpace:
    """Work arrays of the coarse correction for ``nc`` unknowns, and the factorised coarse
    matrix of the current step (see the module docstring).

    Call :meth:`build` with the groups and the matrix B of the normal equations each step,
    then pass the object to :func:`sphframe.linalg.solve_normal`.
    """

    #: a group whose coarse diagonal is at most this fraction of its members' diagonals summed
    #: is a null mode (a droplet no fixed pressure holds: its members' gradients cancel to
    #: round-off, ~1e-16 relative) and is dropped; a group of a connected fluid has ~0.01-0.3
    NULL_TOL = 1e-8
    #: pivots at or below this fraction of their diagonal drop their group (a group that
    #: depends on the ones before it: a detached blob of several groups)
    PIVOT_TOL = 1e-8

    def __init__(self, nc: int):
        self.nc = nc
        self.keys = np.zeros(nc, dtype=np.int64)
        self.groups = np.full(nc, -1, dtype=np.int64)
        self.cell_group = np.zeros(16, dtype=np.int64)
        self.first = np.zeros(nc, dtype=np.int64)
        self.env_ptr = np.zeros(nc + 1, dtype=np.int64)
        self.alive = np.zeros(nc, dtype=np.int8)
        self.y = np.zeros(nc)
        self.scale = np.zeros(nc)
        self.env = np.zeros(16)
        self.sg = np.zeros((CHUNKS, 64), dtype=np.int64)
        self.sv = np.zeros((CHUNKS, 64, 4))
        self._chunk_rows(16)
        self.glo = np.zeros(CHUNKS, dtype=np.int64)
        self.ghi = np.zeros(CHUNKS, dtype=np.int64)
        self.off = np.zeros(CHUNKS + 1, dtype=np.int64)
        self.cbuf = np.zeros(16)
        self.ng = 0

    def _chunk_rows(self, ng):
        # each row chunk's own first group and diagonal scale per group (groups, not unknowns:
        # ~16 times fewer)
        self.fbuf = np.zeros((CHUNKS, ng), dtype=np.int64)
        self.sbuf = np.zeros((CHUNKS, ng))

    def build(self, B, weight, mask, ng: int) -> None:
        """Assemble and factorise ``P^T B^T W B P`` for the groups in ``self.groups`` (``ng``
        of them) over the unmasked columns of B (a :class:`sphframe.linalg.BlockRows`)."""
        self.ng = ng
        if ng > self.fbuf.shape[1]:
            self._chunk_rows(int(ng * 1.25) + 16)
        size = _envelope(B.indptr, B.indices, self.groups, mask, ng, self.first, self.env_ptr,
                         self.fbuf, self.glo, self.ghi)
        if size > self.env.shape[0]:
            self.env = np.zeros(int(size * 1.25) + 16)
        spans = _chunk_spans(self.env_ptr, self.glo, self.ghi, self.off)
        if spans > self.cbuf.shape[0]:
            self.cbuf = np.zeros(int(spans * 1.25) + 16)
        width = longest_row(B.indptr)
        if width > self.sg.shape[1] or B.values.shape[1] > self.sv.shape[2]:
            self.sg = np.zeros((CHUNKS, width + 16), dtype=np.int64)
            self.sv = np.zeros((CHUNKS, width + 16, max(4, B.values.shape[1])))
        _assemble_coarse_matrix(B.indptr, B.indices, B.values, weight, self.groups, mask,
                                self.first, self.env_ptr, self.env, self.sg, self.sv,
                                self.scale[:ng], self.glo, self.ghi, self.off, self.cbuf,
                                self.sbuf)
        _factorise(self.first, self.env_ptr, self.env, ng, self.alive, self.scale,
                   self.NULL_TOL, self.PIVOT_TOL)
