"""The generic discrete SPH operators (kernel sums, gradients, divergences: paper Eqs. 3, 5, 9,
11, 13), compiled with numba; a scheme's own discretisations live in its plugin.

Every pair operator evaluates target particles ``i`` in ``[i0, i1)`` against their neighbours
in a pair table ``pairs = nbrs.pairs(positions)`` (see
:meth:`sphframe.neighbours.NeighbourList.pairs`: neighbour indices, separations r_ij, F(r_ij)
and W(r_ij), computed once per set of positions), and writes into a preallocated ``out``
(nothing is allocated). Conventions: ``r_ij = r_i - r_j``, ``grad_i W_ij = F(r_ij) r_ij`` is the
gradient with respect to ``r_i``; masses in kg (per metre in 2-D), densities kg/m^3.
Each target is computed independently with a fixed neighbour order, so results do not depend on
the number of threads. Sums are kept in scalars for up to three components (dim <= 3) so the
compiler holds them in registers. Pair loops run in parallel (``prange``); per-particle updates
with a few operations each (``axpy``, ``add_uniform``, ``limit_correction``) are serial, since a
``parallel=True`` kernel costs 0.3-0.6 s more to compile on a cold cache and gains nothing at
these sizes.
"""

from __future__ import annotations

from numba import njit, prange

#: LLVM fast-math flags for the pair loops: reassociation and contraction let the sums
#: vectorise (about 2x on one core) while NaN and infinity keep their meaning, so a blow-up is
#: still detected. Each particle's sum runs in a fixed order on one thread, so results stay
#: independent of the thread count.
FASTMATH = {"reassoc", "contract", "arcp", "nsz", "afn"}


@njit(cache=True, inline="always")
def _vec(a, i, dim):
    """Row i of an (n, dim) array as three scalars (zeros beyond dim)."""
    return a[i, 0], (a[i, 1] if dim > 1 else 0.0), (a[i, 2] if dim > 2 else 0.0)


@njit(cache=True, inline="always")
def _sep(rij, i, n, dim):
    """r_ij of the n-th pair of i as three scalars [m]."""
    return rij[i, n, 0], (rij[i, n, 1] if dim > 1 else 0.0), (rij[i, n, 2] if dim > 2 else 0.0)


@njit(cache=True, inline="always")
def _store(out, i, dim, x, y, z):
    """The first dim of (x, y, z) into row i of ``out``."""
    out[i, 0] = x
    if dim > 1:
        out[i, 1] = y
    if dim > 2:
        out[i, 2] = z


@njit(cache=True, inline="always")
def _tensor(t, i, dim):
    """t[i] of an (n, dim, dim) array as nine scalars, row-major (zeros beyond dim)."""
    t00 = t[i, 0, 0]
    t01 = t[i, 0, 1] if dim > 1 else 0.0
    t02 = t[i, 0, 2] if dim > 2 else 0.0
    t10 = t[i, 1, 0] if dim > 1 else 0.0
    t11 = t[i, 1, 1] if dim > 1 else 0.0
    t12 = t[i, 1, 2] if dim > 2 else 0.0
    t20 = t[i, 2, 0] if dim > 2 else 0.0
    t21 = t[i, 2, 1] if dim > 2 else 0.0
    t22 = t[i, 2, 2] if dim > 2 else 0.0
    return t00, t01, t02, t10, t11, t12, t20, t21, t22


#: Public names of the row helpers, for plugins' own compiled pair loops:
#: ``r0, r1, r2 = pair_separation(rij, i, n, dim)`` (r_ij of the n-th pair of i, zeros beyond
#: dim), ``t00, ..., t22 = tensor_entries(t, i, dim)`` (t[i] row-major, zeros beyond dim),
#: ``x, y, z = particle_vector(a, i, dim)`` (row i of an (n, dim) array, zeros beyond dim) and
#: ``store_vector(out, i, dim, x, y, z)`` (the first dim of them into row i).
pair_separation = _sep
tensor_entries = _tensor
particle_vector = _vec
store_vector = _store


@njit(cache=True, inline="always")
def _store_tensor(out, i, dim, t00, t01, t02, t10, t11, t12, t20, t21, t22):
    out[i, 0, 0] = t00
    if dim > 1:
        out[i, 0, 1] = t01
        out[i, 1, 0] = t10
        out[i, 1, 1] = t11
    if dim > 2:
        out[i, 0, 2] = t02
        out[i, 1, 2] = t12
        out[i, 2, 0] = t20
        out[i, 2, 1] = t21
        out[i, 2, 2] = t22


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def shepard_sum(pairs, mass, rho, i0, i1, out):
    """Kernel sum ``sum_j (m_j/rho_j) W_ij`` including ``j = i`` (Eq. 3 with A = 1) [-]."""
    count, index, wk, w0 = pairs.count, pairs.index, pairs.w, pairs.w0
    for i in prange(i0, i1):
        s = mass[i] / rho[i] * w0
        for n in range(count[i]):
            j = index[i, n]
            s += mass[j] / rho[j] * wk[i, n]
        out[i] = s


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def density_summation(pairs, mass, i0, i1, out):
    """Summation density ``rho_i = sum_j m_j W_ij`` including ``j = i`` (Eq. 3 with A = rho)
    [kg/m^3]; deficient near a free surface, where neighbours are missing."""
    count, index, wk, w0 = pairs.count, pairs.index, pairs.w, pairs.w0
    for i in prange(i0, i1):
        s = mass[i] * w0
        for n in range(count[i]):
            s += mass[index[i, n]] * wk[i, n]
        out[i] = s


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def gradient_symmetric(pairs, mass, rho, a, i0, i1, out):
    """``(1/rho grad A)_i = sum_j m_j (A_i/rho_i^2 + A_j/rho_j^2) grad_i W_ij`` (Eq. 5).

    For A = pressure [Pa] the result is an acceleration times -1 [m/s^2]. Pairwise
    antisymmetric, so the total momentum exchanged between particles is zero.
    """
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = out.shape[1]
    for i in prange(i0, i1):
        ai = a[i] / (rho[i] * rho[i])
        s0 = s1 = s2 = 0.0
        for n in range(count[i]):
            j = index[i, n]
            f = mass[j] * (ai + a[j] / (rho[j] * rho[j])) * fk[i, n]
            r0, r1, r2 = _sep(rij, i, n, dim)
            s0 += f * r0
            s1 += f * r1
            s2 += f * r2
        _store(out, i, dim, s0, s1, s2)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _velocity_gradient_2d(pairs, mass, rho, v, i0, i1, out):
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    for i in prange(i0, i1):
        u0, u1 = v[i, 0], v[i, 1]
        g00 = g01 = g10 = g11 = 0.0
        for n in range(count[i]):
            j = index[i, n]
            f = mass[j] / rho[j] * fk[i, n]
            d0, d1 = f * (v[j, 0] - u0), f * (v[j, 1] - u1)
            r0, r1 = rij[i, n, 0], rij[i, n, 1]
            g00 += d0 * r0
            g01 += d0 * r1
            g10 += d1 * r0
            g11 += d1 * r1
        out[i, 0, 0], out[i, 0, 1], out[i, 1, 0], out[i, 1, 1] = g00, g01, g10, g11


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _velocity_gradient_nd(pairs, mass, rho, v, i0, i1, out):
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = v.shape[1]
    for i in prange(i0, i1):
        u0, u1, u2 = _vec(v, i, dim)
        g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
        for n in range(count[i]):
            j = index[i, n]
            f = mass[j] / rho[j] * fk[i, n]
            w0_, w1_, w2_ = _vec(v, j, dim)
            d0, d1, d2 = f * (w0_ - u0), f * (w1_ - u1), f * (w2_ - u2)
            r0, r1, r2 = _sep(rij, i, n, dim)
            g00 += d0 * r0
            g01 += d0 * r1
            g02 += d0 * r2
            g10 += d1 * r0
            g11 += d1 * r1
            g12 += d1 * r2
            g20 += d2 * r0
            g21 += d2 * r1
            g22 += d2 * r2
        _store_tensor(out, i, dim, g00, g01, g02, g10, g11, g12, g20, g21, g22)


def velocity_gradient(pairs, mass, rho, v, i0, i1, out):
    """``(grad v)_i[a, b] = d v_a / d x_b = sum_j (m_j/rho_j) (v_j - v_i)_a (grad_i W_ij)_b``
    (the velocity gradient of Eq. 9) [1/s]; ``out`` has shape (n, dim, dim).

    Tensor sums run about 1.5x faster with the 2-D case compiled on its own (four sums instead
    of nine), so this picks the compiled loop by dimension.
    """
    if v.shape[1] == 2:
        _velocity_gradient_2d(pairs, mass, rho, v, i0, i1, out)
    else:
        _velocity_gradient_nd(pairs, mass, rho, v, i0, i1, out)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _divergence_symmetric_2d(pairs, mass, rho, tau, i0, i1, out):
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    for i in prange(i0, i1):
        c = 1.0 / (rho[i] * rho[i])
        a00, a01, a10, a11 = tau[i, 0, 0] * c, tau[i, 0, 1] * c, tau[i, 1, 0] * c, tau[i, 1, 1] * c
        s0 = s1 = 0.0
        for n in range(count[i]):
            j = index[i, n]
            cj = 1.0 / (rho[j] * rho[j])
            f = mass[j] * fk[i, n]
            r0, r1 = rij[i, n, 0], rij[i, n, 1]
            s0 += f * ((a00 + tau[j, 0, 0] * cj) * r0 + (a01 + tau[j, 0, 1] * cj) * r1)
            s1 += f * ((a10 + tau[j, 1, 0] * cj) * r0 + (a11 + tau[j, 1, 1] * cj) * r1)
        out[i, 0], out[i, 1] = s0, s1


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _divergence_symmetric_nd(pairs, mass, rho, tau, i0, i1, out):
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = out.shape[1]
    for i in prange(i0, i1):
        c = 1.0 / (rho[i] * rho[i])
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = _tensor(tau, i, dim)
        s0 = s1 = s2 = 0.0
        for n in range(count[i]):
            j = index[i, n]
            cj = 1.0 / (rho[j] * rho[j])
            b00, b01, b02, b10, b11, b12, b20, b21, b22 = _tensor(tau, j, dim)
            f = mass[j] * fk[i, n]
            r0, r1, r2 = _sep(rij, i, n, dim)
            s0 += f * ((a00 * c + b00 * cj) * r0 + (a01 * c + b01 * cj) * r1
                       + (a02 * c + b02 * cj) * r2)
            s1 += f * ((a10 * c + b10 * cj) * r0 + (a11 * c + b11 * cj) * r1
                       + (a12 * c + b12 * cj) * r2)
            s2 += f * ((a20 * c + b20 * cj) * r0 + (a21 * c + b21 * cj) * r1
                       + (a22 * c + b22 * cj) * r2)
        _store(out, i, dim, s0, s1, s2)


def divergence_symmetric(pairs, mass, rho, tau, i0, i1, out):
    """``(1/rho div tau)_i = sum_j m_j (tau_i/rho_i^2 + tau_j/rho_j^2) . grad_i W_ij`` (Eq. 11).

    ``tau`` (n, dim, dim) [Pa]; ``out`` (n, dim) [m/s^2]. Pairwise antisymmetric for symmetric
    tau, so it conserves momentum. Picks a 2-D or general compiled loop, as
    :func:`velocity_gradient`.
    """
    if out.shape[1] == 2:
        _divergence_symmetric_2d(pairs, mass, rho, tau, i0, i1, out)
    else:
        _divergence_symmetric_nd(pairs, mass, rho, tau, i0, i1, out)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def continuity_rate(pairs, mass, v, i0, i1, j0, j1, out):
    """``(D rho/Dt)_i = sum_j m_j (v_i - v_j) . grad_i W_ij`` (Eq. 13) over neighbours j in
    ``[j0, j1)`` only (all particles: ``0, n``) [kg/m^3/s]."""
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = v.shape[1]
    for i in prange(i0, i1):
        u0, u1, u2 = _vec(v, i, dim)
        s = 0.0
        for n in range(count[i]):
            j = index[i, n]
            if j < j0 or j >= j1:
                continue
            w0_, w1_, w2_ = _vec(v, j, dim)
            r0, r1, r2 = _sep(rij, i, n, dim)
            s += mass[j] * fk[i, n] * ((u0 - w0_) * r0 + (u1 - w1_) * r1 + (u2 - w2_) * r2)
        out[i] = s


@njit(cache=True, fastmath=FASTMATH)
def axpy(y, a, x, i0, i1):
    """``y[i] += a x[i]`` for rows i in [i0, i1) (vectors or scalars)."""
    yf = y.reshape(y.shape[0], -1)
    xf = x.reshape(x.shape[0], -1)
    for i in range(i0, i1):
        for k in range(yf.shape[1]):
            yf[i, k] += a * xf[i, k]


@njit(cache=True, fastmath=FASTMATH)
def add_uniform(y, c, scale, i0, i1):
    """``y[i, :] += scale * c`` for rows in [i0, i1) (e.g. gravity times dt)."""
    for i in range(i0, i1):
        for k in range(y.shape[1]):
            y[i, k] += scale * c[k]


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def affine(out, c, a, x, i0, i1):
    """``out[i] = c + a x[i]`` for scalars in [i0, i1)."""
    for i in prange(i0, i1):
        out[i] = c + a * x[i]


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def strain_rate(grad, i0, i1, d_out, gamma_out):
    """Strain-rate tensor ``D = (grad v + grad v^T)/2`` [1/s] and shear rate
    ``gamma_dot = sqrt(2 D:D)`` [1/s] (so simple shear u = G y gives G)."""
    dim = grad.shape[1]
    for i in prange(i0, i1):
        s = 0.0
        for a_ in range(dim):
            for b in range(dim):
                d = 0.5 * (grad[i, a_, b] + grad[i, b, a_])
                d_out[i, a_, b] = d
                s += d * d
        gamma_out[i] = (2.0 * s) ** 0.5


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def viscous_stress(d, eta, i0, i1, tau_out):
    """Generalized-Newtonian stress ``tau = 2 eta(gamma_dot) D`` [Pa] (Eq. 10)."""
    dim = d.shape[1]
    for i in prange(i0, i1):
        for a_ in range(dim):
            for b in range(dim):
                tau_out[i, a_, b] = 2.0 * eta[i] * d[i, a_, b]


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def kernel_sum_gradient(pairs, mass, rho, i0, i1, out):
    """Gradient of the kernel sum, ``grad C_i = sum_j (m_j/rho_j) grad_i W_ij`` [1/m]: zero in
    a uniform particle arrangement, pointing towards denser regions (used by particle shifting
    and free-surface normals)."""
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = out.shape[1]
    for i in prange(i0, i1):
        s0 = s1 = s2 = 0.0
        for n in range(count[i]):
            j = index[i, n]
            f = mass[j] / rho[j] * fk[i, n]
            r0, r1, r2 = _sep(rij, i, n, dim)
            s0 += f * r0
            s1 += f * r1
            s2 += f * r2
        _store(out, i, dim, s0, s1, s2)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def gradient_correction_matrix(pairs, mass, rho, i0, i1, j0, j1, out):
    """Kernel-gradient correction (Bonet & Lok 1999): ``out[i] = (M_i^T)^-1`` with the moment
    ``M_i = sum_j (m_j/rho_j) (r_j - r_i) (x) grad_i W_ij`` over neighbours j in ``[j0, j1)``
    (all: ``0, n``) [-], shape (n, dim, dim), dim 2 or 3.

    With it :func:`gradient_corrected` is exact for linear fields at every particle, also where
    the kernel support is truncated (walls, free surface). A particle whose moment is singular
    (fewer than dim + 1 neighbours not on a line/plane) gets the identity.
    """
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = out.shape[1]
    for i in prange(i0, i1):
        # M^T[b, a] = -sum f r_a r_b is symmetric: accumulate its six distinct entries
        m00 = m01 = m02 = m11 = m12 = m22 = 0.0
        for n in range(count[i]):
            j = index[i, n]
            if j < j0 or j >= j1:
                continue
            f = -mass[j] / rho[j] * fk[i, n]
            r0, r1, r2 = _sep(rij, i, n, dim)
            m00 += f * r0 * r0
            m01 += f * r0 * r1
            m02 += f * r0 * r2
            m11 += f * r1 * r1
            m12 += f * r1 * r2
            m22 += f * r2 * r2
        _store_tensor(out, i, dim, m00, m01, m02, m01, m11, m12, m02, m12, m22)
        _invert_in_place(out[i], dim)


@njit(cache=True)
def limit_correction(corr, max_gain, i0, i1):
    """Replace correction matrices that amplify by more than ``max_gain`` (their Frobenius norm
    above ``max_gain * sqrt(dim)``) with the identity; returns how many were replaced.

    A particle with a few neighbours on one side (a splash, the tip of a thin jet) has a
    near-singular moment matrix, and its corrected gradient would amplify every pressure
    difference; with the identity it falls back to the uncorrected difference gradient. A flat
    free surface (half the support) has a gain of about 2, so ``max_gain = 3`` leaves it
    corrected.
    """
    dim = corr.shape[1]
    limit = max_gain * max_gain * dim
    replaced = 0
    for i in range(i0, i1):
        s = 0.0
        for a in range(dim):
            for b in range(dim):
                s += corr[i, a, b] * corr[i, a, b]
        if s > limit:
            for a in range(dim):
                for b in range(dim):
                    corr[i, a, b] = 1.0 if a == b else 0.0
            replaced += 1
    return replaced


@njit(cache=True, inline="always")
def _invert_in_place(m, dim):
    if dim == 2:
        a, b, c, d = m[0, 0], m[0, 1], m[1, 0], m[1, 1]
        det = a * d - b * c
        scale = abs(a) + abs(b) + abs(c) + abs(d)
        if abs(det) <= 1e-12 * scale * scale:
            m[0, 0], m[0, 1], m[1, 0], m[1, 1] = 1.0, 0.0, 0.0, 1.0
            return
        m[0, 0], m[0, 1], m[1, 0], m[1, 1] = d / det, -b / det, -c / det, a / det
        return
    c00 = m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]
    c01 = m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]
    c02 = m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]
    det = m[0, 0] * c00 + m[0, 1] * c01 + m[0, 2] * c02
    scale = 0.0
    for a_ in range(3):
        for b in range(3):
            scale += abs(m[a_, b])
    if abs(det) <= 1e-12 * scale * scale * scale:
        for a_ in range(3):
            for b in range(3):
                m[a_, b] = 1.0 if a_ == b else 0.0
        return
    c10 = m[0, 2] * m[2, 1] - m[0, 1] * m[2, 2]
    c11 = m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]
    c12 = m[0, 1] * m[2, 0] - m[0, 0] * m[2, 1]
    c20 = m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]
    c21 = m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]
    c22 = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
    m[0, 0], m[0, 1], m[0, 2] = c00 / det, c10 / det, c20 / det
    m[1, 0], m[1, 1], m[1, 2] = c01 / det, c11 / det, c21 / det
    m[2, 0], m[2, 1], m[2, 2] = c02 / det, c12 / det, c22 / det


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def gradient_corrected(pairs, mass, rho, a, corr, i0, i1, j0, j1, out):
    """Corrected gradient of a scalar, ``(grad A)_i = L_i . sum_j (m_j/rho_j)(A_j - A_i)
    grad_i W_ij`` over neighbours j in ``[j0, j1)`` with ``L = corr`` from
    :func:`gradient_correction_matrix` over the same neighbours; exact for linear A
    [units of A / m]. Not antisymmetric: for diagnostics and interpolation, not pair forces."""
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = out.shape[1]
    for i in prange(i0, i1):
        s0 = s1 = s2 = 0.0
        for n in range(count[i]):
            j = index[i, n]
            if j < j0 or j >= j1:
                continue
            f = mass[j] / rho[j] * fk[i, n] * (a[j] - a[i])
            r0, r1, r2 = _sep(rij, i, n, dim)
            s0 += f * r0
            s1 += f * r1
            s2 += f * r2
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = _tensor(corr, i, dim)
        _store(out, i, dim, c00 * s0 + c01 * s1 + c02 * s2, c10 * s0 + c11 * s1 + c12 * s2,
               c20 * s0 + c21 * s1 + c22 * s2)
