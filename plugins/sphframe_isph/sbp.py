"""A summation-by-parts correction of the projection's gradient where the free surface truncates
the kernel (2-D), in compiled code.

The orthogonal projection's divergence is the adjoint of its gradient B: ``D = -B^T M``. With B
the corrected difference gradient, a uniform velocity has a non-zero D where the free surface
truncates the kernel, so a falling block or a moving wave crest sees a spurious pressure
(docs/method.md, "The surface correction: a summation-by-parts gradient"). This module changes B, each step, by the least amount
``delta`` (in the sum of squares of the changed entries) such that

* **rows** keep the gradient exact where the fluid is at rest: a row with no free-surface
  neighbour annihilates every linear function over its changed entries; a row that touches the
  free surface annihilates every linear function that vanishes at ``r_S``, the centroid of the
  surface particles it touches (a hydrostatic pressure vanishes there). A tank at rest stays
  exact whatever ``delta`` is;
* **columns** (every unknown pressure that the rows next to the surface band reach): the column
  sum ``sum_i m_i B'_ik`` is zero and the trace-free part of the first moment
  ``sum_i m_i (r_i - r_k) (x) B'_ik`` is zero, so ``D`` is exact for a uniform velocity and for
  a divergence-free linear one. A column next to a wall keeps only the component of its column
  sum along the wall at zero: the wall may take the flux into it.

The row conditions are met exactly by construction: ``delta = Pi A^T y``, ``Pi`` the orthogonal
projector onto each row's admissible changes (a small dense projector per row) and ``A`` the
column conditions. ``y`` solves ``A Pi A^T y = r`` (``r`` the columns' defects) by conjugate
residuals with a block-Jacobi preconditioner, regularised (``lam``, see ``solve_columns``) and
warm-started from the last step's multipliers; a column system that is not solved to the end
still leaves a valid gradient (rest stays exact), only a smaller part of the defect removed.

The changed gradient is then the projection's gradient, and ``pressure_correction`` must apply
it (``gradient = "projection"``), so the projection stays orthogonal: it cannot add energy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from sphframe.linalg import CHUNKS, chunk_sum, longest_row

#: constraints of an interior column: column sum (2), trace-free first moment (3)
NCOL = 5
#: kinds of changing rows
ROW_FULL, ROW_TOUCHING, ROW_FROZEN = 1, 2, 3


@njit(cache=True)
def column_moments(indptr, indices, values, mass, pos, mask, nf, cs, tm):
    """Column sums ``cs[k] = sum_i m_i B_ik`` and first moments ``tm[k, 2a + b] = sum_i m_i
    (r_i - r_k)_a B_ik,b`` of the unknown columns (serial: a fixed summation order)."""
    for k in range(nf):
        cs[k, 0] = cs[k, 1] = 0.0
        tm[k, 0] = tm[k, 1] = tm[k, 2] = tm[k, 3] = 0.0
    for i in range(nf):
        mi = mass[i]
        for e in range(indptr[i], indptr[i + 1]):
            k = indices[e]
            if mask[k] == 0:
                continue
            b0 = mi * values[e, 0]
            b1 = mi * values[e, 1]
            d0 = pos[i, 0] - pos[k, 0]
            d1 = pos[i, 1] - pos[k, 1]
            cs[k, 0] += b0
            cs[k, 1] += b1
            tm[k, 0] += d0 * b0
            tm[k, 1] += d0 * b1
            tm[k, 2] += d1 * b0
            tm[k, 3] += d1 * b1


@njit(cache=True, parallel=True)
def wall_tangents(pairs, mass, rho, nf, has_wall, tangent):
    """``has_wall[i]`` = 1 where fluid particle i has a boundary neighbour; ``tangent[i]`` the
    unit vector along the wall there, normal to sum_w V_w grad W_iw over its boundary
    neighbours (zero where that sum vanishes)."""
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    for i in prange(nf):
        n0 = n1 = 0.0
        hw = 0
        for n in range(count[i]):
            j = index[i, n]
            if j >= nf:
                hw = 1
                f = mass[j] / rho[j] * fk[i, n]
                n0 += f * rij[i, n, 0]
                n1 += f * rij[i, n, 1]
        has_wall[i] = hw
        nn = math.sqrt(n0 * n0 + n1 * n1)
        tangent[i, 0] = -n1 / nn if nn > 0.0 else 0.0
        tangent[i, 1] = n0 / nn if nn > 0.0 else 0.0


@njit(cache=True)
def select(indptr, indices, mask, nf, cs, tm, has_wall, tol_over_dx, band, row_a, kidx, klist,
           row_b):
    """Mark the surface band (unknown columns off the walls whose column sum exceeds
    ``tol_over_dx`` times the mean diagonal first moment), the rows reaching it (``row_a``),
    the columns those rows reach (K: ``kidx[k]`` its index, -1 elsewhere; ``klist`` in
    discovery order) and the rows with an entry in K (``row_b``: the rows that change).
    Returns the number of columns in K."""
    s = 0.0
    c = 0
    for k in range(nf):
        if mask[k] != 0 and has_wall[k] == 0:
            s += abs(tm[k, 0]) + abs(tm[k, 3])
            c += 2
    for k in range(nf):
        kidx[k] = -1
        band[k] = 0
        row_a[k] = 0
        row_b[k] = 0
    if c == 0:
        return 0
    thr = tol_over_dx * s / c
    for k in range(nf):
        if mask[k] != 0 and has_wall[k] == 0 and math.hypot(cs[k, 0], cs[k, 1]) > thr:
            band[k] = 1
    for i in range(nf):
        for e in range(indptr[i], indptr[i + 1]):
            if band[indices[e]] != 0:
                row_a[i] = 1
                break
    nk = 0
    for i in range(nf):
        if row_a[i] == 0:
            continue
        for e in range(indptr[i], indptr[i + 1]):
            k = indices[e]
            if mask[k] != 0 and kidx[k] < 0:
                kidx[k] = nk
                klist[nk] = k
                nk += 1
    for i in range(nf):
        for e in range(indptr[i], indptr[i + 1]):
            if kidx[indices[e]] >= 0:
                row_b[i] = 1
                break
    return nk


@njit(cache=True, parallel=True)
def row_projectors(indptr, indices, kidx, row_b, pairs, mask, pos, nf, rtype, centre, ginv):
    """Per changing row: its reference point (itself, or the centroid r_S of the surface
    particles it touches) and the inverse Gram matrix ``ginv[i]`` (3 x 3) of its conditions
    over its changing entries (1, x - c, y - c; without the constant on a row touching the
    surface). ``rtype[i]``: ROW_FULL, ROW_TOUCHING, or ROW_FROZEN where the conditions leave
    no freedom (the row is left as it is)."""
    count, index = pairs.count, pairs.index
    for i in prange(nf):
        rtype[i] = ROW_FROZEN
        if row_b[i] == 0:
            continue
        cnt = 0
        c0 = c1 = 0.0
        if mask[i] == 0:
            cnt = 1
            c0 = pos[i, 0]
            c1 = pos[i, 1]
        for n in range(count[i]):
            j = index[i, n]
            if j < nf and mask[j] == 0:
                cnt += 1
                c0 += pos[j, 0]
                c1 += pos[j, 1]
        full = cnt == 0
        if full:
            c0 = pos[i, 0]
            c1 = pos[i, 1]
        else:
            c0 /= cnt
            c1 /= cnt
        centre[i, 0] = c0
        centre[i, 1] = c1
        g00 = g01 = g02 = g11 = g12 = g22 = 0.0
        ne = 0
        u0 = 1.0 if full else 0.0
        for e in range(indptr[i], indptr[i + 1]):
            k = indices[e]
            if kidx[k] < 0:
                continue
            ne += 1
            u1 = pos[k, 0] - c0
            u2 = pos[k, 1] - c1
            g00 += u0 * u0
            g01 += u0 * u1
            g02 += u0 * u2
            g11 += u1 * u1
            g12 += u1 * u2
            g22 += u2 * u2
        for a in range(3):
            for b in range(3):
                ginv[i, a, b] = 0.0
        ncond = 3 if full else 2
        tr = g11 + g22
        if ne <= ncond or tr <= 0.0:
            continue
        if full:
            a00 = g11 * g22 - g12 * g12
            a01 = g02 * g12 - g01 * g22
            a02 = g01 * g12 - g02 * g11
            det = g00 * a00 + g01 * a01 + g02 * a02
            if not det > 1e-10 * g00 * tr * tr:
                continue
            a11 = g00 * g22 - g02 * g02
            a12 = g01 * g02 - g00 * g12
            a22 = g00 * g11 - g01 * g01
            ginv[i, 0, 0] = a00 / det
            ginv[i, 0, 1] = ginv[i, 1, 0] = a01 / det
            ginv[i, 0, 2] = ginv[i, 2, 0] = a02 / det
            ginv[i, 1, 1] = a11 / det
            ginv[i, 1, 2] = ginv[i, 2, 1] = a12 / det
            ginv[i, 2, 2] = a22 / det
            rtype[i] = ROW_FULL
        else:
            det = g11 * g22 - g12 * g12
            if not det > 1e-10 * tr * tr:
                continue
            ginv[i, 1, 1] = g22 / det
            ginv[i, 1, 2] = ginv[i, 2, 1] = -g12 / det
            ginv[i, 2, 2] = g11 / det
            rtype[i] = ROW_TOUCHING


@njit(cache=True)
def column_index(indptr, indices, kidx, nk, nf, colptr, colrow, cursor):
    """The rows of each K column's entries, in row order (``colrow[colptr[q]:colptr[q + 1]]``),
    for the parallel column sums."""
    for q in range(nk + 1):
        colptr[q] = 0
    for i in range(nf):
        for e in range(indptr[i], indptr[i + 1]):
            q = kidx[indices[e]]
            if q >= 0:
                colptr[q + 1] += 1
    for q in range(nk):
        colptr[q + 1] += colptr[q]
    for q in range(nk):
        cursor[q] = colptr[q]
    for i in range(nf):
        for e in range(indptr[i], indptr[i + 1]):
            q = kidx[indices[e]]
            if q >= 0:
                colrow[cursor[q]] = i
                cursor[q] += 1


@njit(cache=True, parallel=True)
def column_setup(colptr, colrow, klist, nk, mass, pos, has_wall, tangent, cs, tm, rhs,
                 gram, pinv):
    """Each K column's defect (``rhs``: minus its column sum and trace-free moment, or minus
    the column sum along the wall), the Gram matrix of its conditions over its entries
    (``gram``: the diagonal block of A A^T) and its inverse (``pinv``, the block-Jacobi
    preconditioner)."""
    for q in prange(nk):
        k = klist[q]
        for a in range(NCOL):
            rhs[q, a] = 0.0
            for b in range(NCOL):
                pinv[q, a, b] = 0.0
                gram[q, a, b] = 0.0
        if has_wall[k] != 0:
            t0, t1 = tangent[k, 0], tangent[k, 1]
            rhs[q, 0] = -(t0 * cs[k, 0] + t1 * cs[k, 1])
            g = 0.0
            for s in range(colptr[q], colptr[q + 1]):
                w = mass[colrow[s]]
                g += w * w * (t0 * t0 + t1 * t1)
            gram[q, 0, 0] = g
            pinv[q, 0, 0] = 1.0 / g if g > 0.0 else 0.0
            continue
        rhs[q, 0] = -cs[k, 0]
        rhs[q, 1] = -cs[k, 1]
        rhs[q, 2] = -tm[k, 1]
        rhs[q, 3] = -tm[k, 2]
        rhs[q, 4] = -(tm[k, 0] - tm[k, 3])
        s0 = s1 = s2 = s00 = s01 = s11 = 0.0
        for s in range(colptr[q], colptr[q + 1]):
            i = colrow[s]
            w2 = mass[i] * mass[i]
            d0 = pos[i, 0] - pos[k, 0]
            d1 = pos[i, 1] - pos[k, 1]
            s0 += w2
            s1 += w2 * d0
            s2 += w2 * d1
            s00 += w2 * d0 * d0
            s01 += w2 * d0 * d1
            s11 += w2 * d1 * d1
        G = gram[q]
        G[0, 0] = s0
        G[0, 3] = G[3, 0] = s2
        G[0, 4] = G[4, 0] = s1
        G[1, 1] = s0
        G[1, 2] = G[2, 1] = s1
        G[1, 4] = G[4, 1] = -s2
        G[2, 2] = s00
        G[2, 4] = G[4, 2] = -s01
        G[3, 3] = s11
        G[3, 4] = G[4, 3] = s01
        G[4, 4] = s00 + s11
        for a in range(NCOL):
            for b in range(NCOL):
                pinv[q, a, b] = G[a, b]
        _invert_spd(pinv[q], NCOL)


@njit(cache=True)
def _invert_spd(G, n):
    """Invert a small symmetric positive semi-definite matrix in place (Gauss-Jordan with a
    relative floor on the pivots: a rank-deficient block is regularised, never singular)."""
    tr = 0.0
    for a in range(n):
        tr += G[a, a]
    floor = 1e-12 * tr / n if tr > 0.0 else 1.0
    for a in range(n):
        G[a, a] += floor
    for c in range(n):
        piv = G[c, c]
        G[c, c] = 1.0
        for b in range(n):
            G[c, b] /= piv
        for r in range(n):
            if r != c:
                f = G[r, c]
                G[r, c] = 0.0
                for b in range(n):
                    G[r, b] -= f * G[c, b]


@njit(cache=True, inline="always")
def _entry(i, k, q, mi, pos, has_wall, tangent, x):
    """Entry (i, k) of a changing row, its column q in K: the column's geometry (a, b) =
    r_i - r_k (the wall's tangent at k for a wall column) and the entry's share
    (z0, z1) = m_i A_e^T x[q] of the column multipliers x."""
    if has_wall[k] != 0:
        a = tangent[k, 0]
        b = tangent[k, 1]
        z0 = mi * a * x[q, 0]
        z1 = mi * b * x[q, 0]
    else:
        a = pos[i, 0] - pos[k, 0]
        b = pos[i, 1] - pos[k, 1]
        z0 = mi * (x[q, 0] + b * x[q, 3] + a * x[q, 4])
        z1 = mi * (x[q, 1] + a * x[q, 2] - b * x[q, 4])
    return a, b, z0, z1


@njit(cache=True, inline="always")
def _row_coefficients(i, indptr, indices, kidx, rtype, mass, pos, centre, has_wall, tangent,
                      ginv, x, s, sq):
    """Row i's projection onto the changes that keep it linear-exact. Records, for each of its
    entries in K in turn, the share z = m_i A_e^T x (``s[n, 0:2]``), u_e = r_k - r_ref
    (``s[n, 2:4]``), the column's geometry (a, b) (``s[n, 4:6]``) and its column (``sq[n]``,
    ``-1 - q`` for a wall column); returns (n, u0, c00, c01, c02, c10, c11, c12), the
    coefficients of the part the projection removes: ``delta_n = z_n - (c_0 . u, c_1 . u)``
    with u = (u0, u_e)."""
    u0 = 1.0 if rtype[i] == ROW_FULL else 0.0
    mi = mass[i]
    r0, r1 = centre[i, 0], centre[i, 1]
    f00 = f01 = f02 = f10 = f11 = f12 = 0.0
    n = 0
    for e in range(indptr[i], indptr[i + 1]):
        k = indices[e]
        q = kidx[k]
        if q < 0:
            continue
        a, b, z0, z1 = _entry(i, k, q, mi, pos, has_wall, tangent, x)
        u1 = pos[k, 0] - r0
        u2 = pos[k, 1] - r1
        f00 += u0 * z0
        f01 += u1 * z0
        f02 += u2 * z0
        f10 += u0 * z1
        f11 += u1 * z1
        f12 += u2 * z1
        s[n, 0] = z0
        s[n, 1] = z1
        s[n, 2] = u1
        s[n, 3] = u2
        s[n, 4] = a
        s[n, 5] = b
        sq[n] = q if has_wall[k] == 0 else -1 - q
        n += 1
    g = ginv[i]
    return (n, u0,
            g[0, 0] * f00 + g[0, 1] * f01 + g[0, 2] * f02,
            g[1, 0] * f00 + g[1, 1] * f01 + g[1, 2] * f02,
            g[2, 0] * f00 + g[2, 1] * f01 + g[2, 2] * f02,
            g[0, 0] * f10 + g[0, 1] * f11 + g[0, 2] * f12,
            g[1, 0] * f10 + g[1, 1] * f11 + g[1, 2] * f12,
            g[2, 0] * f10 + g[2, 1] * f11 + g[2, 2] * f12)


@njit(cache=True, parallel=True)
def add_changes(rows, y, values, scratch, slot):
    """``B' = B + Pi A^T y`` on the changing entries: each entry's share of the column
    conditions' multipliers ``y``, projected row by row onto the changes that keep the row's
    linear exactness (none on a frozen row)."""
    indptr, indices, kidx, row_b, rtype, mass, pos, centre, has_wall, tangent, ginv, nf = rows
    for m in prange(CHUNKS):
        s = scratch[m]
        sq = slot[m]
        for i in range(m * nf // CHUNKS, (m + 1) * nf // CHUNKS):
            if row_b[i] == 0 or rtype[i] == ROW_FROZEN:
                continue
            n, u0, c00, c01, c02, c10, c11, c12 = _row_coefficients(
                i, indptr, indices, kidx, rtype, mass, pos, centre, has_wall, tangent, ginv, y,
                s, sq)
            t = 0
            for e in range(indptr[i], indptr[i + 1]):
                if kidx[indices[e]] < 0:
                    continue
                u1, u2 = s[t, 2], s[t, 3]
                values[e, 0] += s[t, 0] - (c00 * u0 + c01 * u1 + c02 * u2)
                values[e, 1] += s[t, 1] - (c10 * u0 + c11 * u1 + c12 * u2)
                t += 1


@njit(cache=True)
def _column_bands(indptr, indices, kidx, row_b, nf, nk, lo, hi):
    """K columns [lo[m], hi[m]) that the changing rows of row chunk m reach (K is numbered
    in the order the rows discover it, so each chunk's band is narrow)."""
    for m in range(CHUNKS):
        a = nk
        b = 0
        for i in range(m * nf // CHUNKS, (m + 1) * nf // CHUNKS):
            if row_b[i] == 0:
                continue
            for e in range(indptr[i], indptr[i + 1]):
                q = kidx[indices[e]]
                if q >= 0:
                    a = min(a, q)
                    b = max(b, q + 1)
        lo[m] = a
        hi[m] = max(a, b)


@njit(cache=True, parallel=True)
def _scatter_columns(indptr, indices, kidx, row_b, rtype, mass, pos, centre, has_wall, tangent,
                     ginv, nf, x, lo, hi, buf, scratch, slot):
    """``buf[m]`` = row chunk m's part of ``A Pi A^T x``, in one pass over the changing rows:
    each row's changes ``delta = Pi A^T x`` are formed from the positions and at once
    scattered into the conditions of their columns, so no per-entry array is read or written
    but a row's worth of ``scratch`` and ``slot`` (a few kB per chunk, in cache): each entry's
    share and geometry, and its column (``-1 - q`` for a wall column)."""
    for m in prange(CHUNKS):
        for q in range(lo[m], hi[m]):
            for c in range(NCOL):
                buf[m, q, c] = 0.0
        s = scratch[m]
        sq = slot[m]
        for i in range(m * nf // CHUNKS, (m + 1) * nf // CHUNKS):
            if row_b[i] == 0 or rtype[i] == ROW_FROZEN:
                continue
            n, u0, c00, c01, c02, c10, c11, c12 = _row_coefficients(
                i, indptr, indices, kidx, rtype, mass, pos, centre, has_wall, tangent, ginv, x,
                s, sq)
            mi = mass[i]
            for t in range(n):
                u1, u2, a, b = s[t, 2], s[t, 3], s[t, 4], s[t, 5]
                x0 = mi * (s[t, 0] - (c00 * u0 + c01 * u1 + c02 * u2))
                x1 = mi * (s[t, 1] - (c10 * u0 + c11 * u1 + c12 * u2))
                q = sq[t]
                if q < 0:
                    buf[m, -1 - q, 0] += a * x0 + b * x1
                else:
                    buf[m, q, 0] += x0
                    buf[m, q, 1] += x1
                    buf[m, q, 2] += a * x1
                    buf[m, q, 3] += b * x0
                    buf[m, q, 4] += a * x0 - b * x1


@njit(cache=True, inline="always")
def _block(M, x, q, a):
    """Row a of column q's 5 x 5 block M[q] applied to x[q]."""
    s = 0.0
    for b in range(NCOL):
        s += M[q, a, b] * x[q, b]
    return s


@njit(cache=True, parallel=True)
def _gather_columns(lo, hi, buf, gram, lam, x, out, nk, part):
    """``out = sum_m buf[m] + lam G x`` per column, the chunks added in chunk order; returns
    x . out (both independent of the thread count)."""
    for m in prange(CHUNKS):
        acc = 0.0
        for q in range(m * nk // CHUNKS, (m + 1) * nk // CHUNKS):
            v0 = v1 = v2 = v3 = v4 = 0.0
            for c in range(CHUNKS):
                if lo[c] <= q and q < hi[c]:
                    v0 += buf[c, q, 0]
                    v1 += buf[c, q, 1]
                    v2 += buf[c, q, 2]
                    v3 += buf[c, q, 3]
                    v4 += buf[c, q, 4]
            out[q, 0] = v0 + lam * _block(gram, x, q, 0)
            out[q, 1] = v1 + lam * _block(gram, x, q, 1)
            out[q, 2] = v2 + lam * _block(gram, x, q, 2)
            out[q, 3] = v3 + lam * _block(gram, x, q, 3)
            out[q, 4] = v4 + lam * _block(gram, x, q, 4)
            for a in range(NCOL):
                acc += x[q, a] * out[q, a]
        part[m, 0] = acc
    return chunk_sum(part, 0)


@njit(cache=True, parallel=True)
def _precondition(pinv, r, z, nk, part):
    """``z = P r`` (P the block-Jacobi preconditioner); returns r . z."""
    for m in prange(CHUNKS):
        acc = 0.0
        for q in range(m * nk // CHUNKS, (m + 1) * nk // CHUNKS):
            for a in range(NCOL):
                z[q, a] = _block(pinv, r, q, a)
                acc += r[q, a] * z[q, a]
        part[m, 0] = acc
    return chunk_sum(part, 0)


@njit(cache=True, parallel=True)
def _update(alpha, p, ap, pap, y, r, z, nk, part):
    """``y += alpha p``, ``r -= alpha A p``, ``z -= alpha P A p`` (so z stays P r); returns
    r . z."""
    for m in prange(CHUNKS):
        acc = 0.0
        for q in range(m * nk // CHUNKS, (m + 1) * nk // CHUNKS):
            for c in range(NCOL):
                y[q, c] += alpha * p[q, c]
                r[q, c] -= alpha * ap[q, c]
                z[q, c] -= alpha * pap[q, c]
                acc += r[q, c] * z[q, c]
        part[m, 0] = acc
    return chunk_sum(part, 0)


@njit(cache=True, parallel=True)
def _directions(p, ap, z, az, beta, nk):
    """``p = z + beta p`` and, with it, ``A p = A z + beta A p``."""
    for q in prange(nk):
        for c in range(NCOL):
            p[q, c] = z[q, c] + beta * p[q, c]
            ap[q, c] = az[q, c] + beta * ap[q, c]


@njit(cache=True)
def _regularised(rows, gram, lam, nk, lo, hi, buf, scratch, slot, x, out, part):
    """``out = (A Pi A^T + lam G) x``, G the block diagonal of A A^T; returns x . out.
    ``rows``: the changing rows (see ``SurfaceCorrection.__call__``)."""
    indptr, indices, kidx, row_b, rtype, mass, pos, centre, has_wall, tangent, ginv, nf = rows
    _scatter_columns(indptr, indices, kidx, row_b, rtype, mass, pos, centre, has_wall, tangent,
                     ginv, nf, x, lo, hi, buf, scratch, slot)
    return _gather_columns(lo, hi, buf, gram, lam, x, out, nk, part)


@njit(cache=True)
def _conjugate_residuals(rows, gram, pinv, rhs, lam, rtol, max_iter, bb, nk, vec, lo, hi, buf,
                         scratch, slot, part):
    """Preconditioned conjugate residuals on ``(A Pi A^T + lam G) y = rhs`` from the
    multipliers in ``vec[0]`` (updated in place), at most ``max_iter`` iterations or until
    |r|_P <= rtol |rhs|_P (``bb`` = |rhs|_P^2). Returns (iterations, |r|_P / |rhs|_P)."""
    y, r, z, p, ap, az, pap = vec[0], vec[1], vec[2], vec[3], vec[4], vec[5], vec[6]
    _regularised(rows, gram, lam, nk, lo, hi, buf, scratch, slot, y, ap, part)
    for q in range(nk):
        for c in range(NCOL):
            r[q, c] = rhs[q, c] - ap[q, c]
    rz = _precondition(pinv, r, z, nk, part)
    res = math.sqrt(rz / bb)
    it = 0
    if res > rtol and max_iter > 0:
        zaz = _regularised(rows, gram, lam, nk, lo, hi, buf, scratch, slot, z, az, part)
        for q in range(nk):
            for c in range(NCOL):
                p[q, c] = z[q, c]
                ap[q, c] = az[q, c]
        while it < max_iter:
            apap = _precondition(pinv, ap, pap, nk, part)
            if not (apap > 0.0 and zaz > 0.0):
                break
            alpha = zaz / apap
            rz = _update(alpha, p, ap, pap, y, r, z, nk, part)
            it += 1
            res = math.sqrt(max(rz, 0.0) / bb)
            if res <= rtol or it >= max_iter:
                break
            zaz_new = _regularised(rows, gram, lam, nk, lo, hi, buf, scratch, slot, z, az, part)
            _directions(p, ap, z, az, zaz_new / zaz, nk)
            zaz = zaz_new
    return it, res


@njit(cache=True)
def solve_columns(rows, klist, nk, gram, pinv, rhs, lam, rtol, max_iter, y_last, vec, lo, hi,
                  buf, scratch, slot, part):
    """Preconditioned conjugate residuals on the regularised ``(A Pi A^T + lam G) y = rhs``
    (block-Jacobi P = G^-1), from the multipliers the same columns had last time
    (``y_last``, one row per fluid particle, updated here); again from zero if that leaves a
    residual larger than the defect itself. Leaves the multipliers in ``vec[0]``. Returns
    (iterations, relative residual |r|_P / |rhs|_P).

    Always from the last multipliers, even where they start with more residual than zero
    would: columns that join the band since the last step start with the changes their
    neighbours' multipliers make in the rows they share, a local residual that a few
    iterations remove, while the smooth part that takes many is carried over. In the dam
    break at dx = 0.01 m (t = 0.4 s) the last multipliers start at 1.1-2.9 times the defect,
    and 15 iterations end at 2.2-2.6 % of it (30 at 1.0-1.5 %), against 4.0-4.8 % for 30 from
    zero (which is where the solve restarted when it chose by the starting residual).

    Conjugate residuals, not conjugate gradients: they minimise the residual, so the column
    conditions' defect never ends a step larger than it started. Stopped at their cap on a
    system this ill-conditioned, conjugate gradients' residual could grow: in the dam break at
    dx = 0.01 m it reached 2.8 times the defect at t = 0.318 s, a gradient worse than none, and
    the projection took 13 % of the energy out of the surge in one step.

    Without ``lam`` the system is nearly singular where the free surface meets a wall:
    restarted from zero each step, the solve diverged there in a tank at rest and ``delta``
    followed round-off, which let a mode grow. With it the system is positive definite (the
    preconditioned spectrum lies in [lam, 1 + lam]), ``delta`` is a smooth function of the
    positions, and a defect the rows can reach is removed but for a share of about
    lam / (its singular value + lam)."""
    kidx, nf = rows[2], rows[11]
    y, pap = vec[0], vec[6]
    for q in range(nk):
        for c in range(NCOL):
            y[q, c] = y_last[klist[q], c]
    bb = _precondition(pinv, rhs, pap, nk, part)
    it = 0
    res = 0.0
    if bb > 0.0:
        it, res = _conjugate_residuals(rows, gram, pinv, rhs, lam, rtol, max_iter, bb, nk, vec,
                                       lo, hi, buf, scratch, slot, part)
        if not res <= 1.0:  # a gradient worse than none: from zero instead
            for q in range(nk):
                for c in range(NCOL):
                    y[q, c] = 0.0
            more, res = _conjugate_residuals(rows, gram, pinv, rhs, lam, rtol, max_iter, bb,
                                             nk, vec, lo, hi, buf, scratch, slot, part)
            it += more
    else:
        for q in range(nk):
            for c in range(NCOL):
                y[q, c] = 0.0
    for k in range(nf):
        if kidx[k] < 0:
            for c in range(NCOL):
                y_last[k, c] = 0.0
    for q in range(nk):
        for c in range(NCOL):
            y_last[klist[q], c] = y[q, c]
    return it, res


class SurfaceCorrection:
    """Work arrays and driver of the correction for ``nf`` fluid particles (2-D)."""

    def __init__(self, nf: int, capacity: int):
        self.nf = nf
        self.cs = np.zeros((nf, 2))
        self.tm = np.zeros((nf, 4))
        self.has_wall = np.zeros(nf, dtype=np.int8)
        self.tangent = np.zeros((nf, 2))
        self.band = np.zeros(nf, dtype=np.int8)
        self.row_a = np.zeros(nf, dtype=np.int8)
        self.row_b = np.zeros(nf, dtype=np.int8)
        self.rtype = np.zeros(nf, dtype=np.int8)
        self.kidx = np.zeros(nf, dtype=np.int64)
        self.klist = np.zeros(nf, dtype=np.int64)
        self.colptr = np.zeros(nf + 1, dtype=np.int64)
        self.cursor = np.zeros(nf, dtype=np.int64)
        self.centre = np.zeros((nf, 2))
        self.ginv = np.zeros((nf, 3, 3))
        self.pinv = np.zeros((nf, NCOL, NCOL))
        self.gram = np.zeros((nf, NCOL, NCOL))
        self.part = np.zeros((CHUNKS, 2))
        self.rhs = np.zeros((nf, NCOL))
        self.vec = np.zeros((7, nf, NCOL))  # y, r, z, p, A p, A z, P A p
        self.lo = np.zeros(CHUNKS, dtype=np.int64)
        self.hi = np.zeros(CHUNKS, dtype=np.int64)
        self.buf = np.zeros((CHUNKS, nf, NCOL))  # each row chunk's share of A Pi A^T x
        self._row_scratch(64)
        self._entries(capacity)
        self.last = (0, 0.0, 0)

    def _row_scratch(self, longest):
        self.scratch = np.zeros((CHUNKS, longest, 6))
        self.slot = np.zeros((CHUNKS, longest), dtype=np.int64)

    def _entries(self, cap):
        self.colrow = np.zeros(cap, dtype=np.int64)

    def __call__(self, B, pairs, mass, rho, pos, mask, dx, col_tol, lam, rtol, max_iter,
                 multipliers):
        """Change B's values in place (see the module docstring). ``multipliers`` (nf x 5):
        each fluid particle's column multipliers of the last step, the solve's start, updated
        here; the caller keeps them in a particle field, so that they follow the particles
        when these are reordered. Returns (iterations, relative residual of the column
        conditions, columns changed)."""
        nf = self.nf
        if B.capacity > self.colrow.shape[0]:
            self._entries(B.capacity)
        column_moments(B.indptr, B.indices, B.values, mass, pos, mask, nf, self.cs, self.tm)
        wall_tangents(pairs, mass, rho, nf, self.has_wall, self.tangent)
        nk = select(B.indptr, B.indices, mask, nf, self.cs, self.tm, self.has_wall,
                    col_tol / dx, self.band, self.row_a, self.kidx, self.klist, self.row_b)
        if nk == 0:
            self.last = (0, 0.0, 0)
            return self.last
        row_projectors(B.indptr, B.indices, self.kidx, self.row_b, pairs, mask, pos, nf,
                       self.rtype, self.centre, self.ginv)
        column_index(B.indptr, B.indices, self.kidx, nk, nf, self.colptr, self.colrow,
                     self.cursor)
        rhs = self.rhs
        column_setup(self.colptr, self.colrow, self.klist, nk, mass, pos,
                     self.has_wall, self.tangent, self.cs, self.tm, rhs, self.gram, self.pinv)
        longest = longest_row(B.indptr)
        if longest > self.slot.shape[1]:
            self._row_scratch(longest + longest // 4)
        rows = (B.indptr, B.indices, self.kidx, self.row_b, self.rtype, mass, pos, self.centre,
                self.has_wall, self.tangent, self.ginv, nf)
        _column_bands(B.indptr, B.indices, self.kidx, self.row_b, nf, nk, self.lo, self.hi)
        it, res = solve_columns(rows, self.klist, nk, self.gram, self.pinv, rhs, lam, rtol,
                                max_iter, multipliers, self.vec, self.lo, self.hi, self.buf,
                                self.scratch, self.slot, self.part)
        add_changes(rows, self.vec[0], B.values, self.scratch, self.slot)
        self.last = (it, res, nk)
        return self.last
