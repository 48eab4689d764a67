"""The discrete SPH operators of the scheme (paper Eqs. 3, 5-7, 9, 11, 13), compiled with numba.

Every operator evaluates target particles ``i`` in ``[i0, i1)`` against all their neighbours in
the table ``(count, index)`` of :class:`sphframe.neighbours.NeighbourList`, at the positions
``pos`` passed in, and writes into a preallocated ``out`` (nothing is allocated). ``kern`` is
:attr:`sphframe.kernels.Kernel.tuple`. Conventions: ``r_ij = r_i - r_j``, ``grad_i W_ij``
is the gradient with respect to ``r_i``; masses in kg (per metre in 2-D), densities kg/m^3.
Each target is computed independently with a fixed neighbour order, so results do not depend on
the number of threads.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .kernels import kernel_f, kernel_w

#: LLVM fast-math flags for the pair loops: reassociation and contraction let the sums
#: vectorise (about 2x on one core) while NaN and infinity keep their meaning, so a blow-up is
#: still detected. Each particle's sum runs in a fixed order on one thread, so results stay
#: independent of the thread count.
FASTMATH = {"reassoc", "contract", "arcp", "nsz", "afn"}


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _dist2(pos, i, j):
    """|r_i - r_j|^2 [m^2]."""
    r2 = 0.0
    for k in range(pos.shape[1]):
        d = pos[i, k] - pos[j, k]
        r2 += d * d
    return r2


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def shepard_sum(pos, mass, rho, count, index, kern, i0, i1, out):
    """Kernel sum ``sum_j (m_j/rho_j) W_ij`` including ``j = i`` (Eq. 3 with A = 1) [-]."""
    w0 = kernel_w(0.0, kern)
    for i in prange(i0, i1):
        s = mass[i] / rho[i] * w0
        for n in range(count[i]):
            j = index[i, n]
            r2 = _dist2(pos, i, j)
            s += mass[j] / rho[j] * kernel_w(math.sqrt(r2), kern)
        out[i] = s


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def gradient_symmetric(pos, mass, rho, a, count, index, kern, i0, i1, out):
    """``(1/rho grad A)_i = sum_j m_j (A_i/rho_i^2 + A_j/rho_j^2) grad_i W_ij`` (Eq. 5).

    For A = pressure [Pa] the result is an acceleration times -1 [m/s^2]. Pairwise
    antisymmetric, so the total momentum exchanged between particles is zero.
    """
    dim = pos.shape[1]
    for i in prange(i0, i1):
        ai = a[i] / (rho[i] * rho[i])
        for k in range(dim):
            out[i, k] = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r2 = _dist2(pos, i, j)
            f = mass[j] * (ai + a[j] / (rho[j] * rho[j])) * kernel_f(math.sqrt(r2), kern)
            for k in range(dim):
                out[i, k] += f * (pos[i, k] - pos[j, k])


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def velocity_gradient(pos, mass, rho, v, count, index, kern, i0, i1, out):
    """``(grad v)_i[a, b] = d v_a / d x_b = sum_j (m_j/rho_j) (v_j - v_i)_a (grad_i W_ij)_b``
    (the velocity gradient of Eq. 9) [1/s]; ``out`` has shape (n, dim, dim)."""
    dim = pos.shape[1]
    for i in prange(i0, i1):
        for a_ in range(dim):
            for b in range(dim):
                out[i, a_, b] = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r2 = _dist2(pos, i, j)
            f = mass[j] / rho[j] * kernel_f(math.sqrt(r2), kern)
            for a_ in range(dim):
                dv = v[j, a_] - v[i, a_]
                for b in range(dim):
                    out[i, a_, b] += f * dv * (pos[i, b] - pos[j, b])


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def divergence_symmetric(pos, mass, rho, tau, count, index, kern, i0, i1, out):
    """``(1/rho div tau)_i = sum_j m_j (tau_i/rho_i^2 + tau_j/rho_j^2) . grad_i W_ij`` (Eq. 11).

    ``tau`` (n, dim, dim) [Pa]; ``out`` (n, dim) [m/s^2]. Pairwise antisymmetric for symmetric
    tau, so it conserves momentum.
    """
    dim = pos.shape[1]
    for i in prange(i0, i1):
        ri2 = 1.0 / (rho[i] * rho[i])
        for k in range(dim):
            out[i, k] = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r2 = _dist2(pos, i, j)
            f = mass[j] * kernel_f(math.sqrt(r2), kern)
            rj2 = 1.0 / (rho[j] * rho[j])
            for a_ in range(dim):
                s = 0.0
                for b in range(dim):
                    s += (tau[i, a_, b] * ri2 + tau[j, a_, b] * rj2) * (pos[i, b] - pos[j, b])
                out[i, a_] += f * s


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def continuity_rate(pos, mass, v, count, index, kern, i0, i1, out):
    """``(D rho/Dt)_i = sum_j m_j (v_i - v_j) . grad_i W_ij`` (Eq. 13) [kg/m^3/s]."""
    dim = pos.shape[1]
    for i in prange(i0, i1):
        s = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r2 = 0.0
            dot = 0.0
            for k in range(dim):
                d = pos[i, k] - pos[j, k]
                r2 += d * d
                dot += (v[i, k] - v[j, k]) * d
            s += mass[j] * kernel_f(math.sqrt(r2), kern) * dot
        out[i] = s


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def laplacian_split(pos, mass, rho, a, count, index, kern, eta2, i0, i1, diag, off):
    """The Shao & Lo (2003) Laplacian (Eq. 7) split for point-iterative solvers.

    With ``K_ij = 8 m_j (r_ij . grad_i W_ij) / ((rho_i + rho_j)^2 (|r_ij|^2 + eta^2))`` (< 0),
    writes ``diag_i = sum_j K_ij`` and ``off_i = sum_j K_ij A_j``, so that
    ``(div (1/rho grad A))_i = diag_i A_i - off_i``. ``eta2`` = eta^2 [m^2] (eta = 0.1 h).
    """
    for i in prange(i0, i1):
        sd = 0.0
        so = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r2 = _dist2(pos, i, j)
            rs = rho[i] + rho[j]
            kij = 8.0 * mass[j] * kernel_f(math.sqrt(r2), kern) * r2 / (rs * rs * (r2 + eta2))
            sd += kij
            so += kij * a[j]
        diag[i] = sd
        off[i] = so


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def laplacian(pos, mass, rho, a, count, index, kern, eta2, i0, i1, out):
    """``(div (1/rho grad A))_i`` by Eq. 7 [units of A / (kg/m^3) / m^2]."""
    for i in prange(i0, i1):
        s = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r2 = _dist2(pos, i, j)
            rs = rho[i] + rho[j]
            s += 8.0 * mass[j] * kernel_f(math.sqrt(r2), kern) * r2 / (rs * rs * (r2 + eta2)) * (a[i] - a[j])
        out[i] = s


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def xsph_velocity(pos, mass, rho, v, count, index, kern, eps, i0, i1, j0, j1, out):
    """XSPH: ``v_i + eps sum_j 2 m_j/(rho_i + rho_j) (v_j - v_i) W_ij`` over neighbours j in
    ``[j0, j1)`` only (normally the fluid) [m/s]."""
    dim = pos.shape[1]
    for i in prange(i0, i1):
        for k in range(dim):
            out[i, k] = v[i, k]
        for n in range(count[i]):
            j = index[i, n]
            if j < j0 or j >= j1:
                continue
            r2 = _dist2(pos, i, j)
            f = eps * 2.0 * mass[j] / (rho[i] + rho[j]) * kernel_w(math.sqrt(r2), kern)
            for k in range(dim):
                out[i, k] += f * (v[j, k] - v[i, k])


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def axpy(y, a, x, i0, i1):
    """``y[i] += a x[i]`` for rows i in [i0, i1) (vectors or scalars)."""
    yf = y.reshape(y.shape[0], -1)
    xf = x.reshape(x.shape[0], -1)
    for i in prange(i0, i1):
        for k in range(yf.shape[1]):
            yf[i, k] += a * xf[i, k]


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def add_uniform(y, c, scale, i0, i1):
    """``y[i, :] += scale * c`` for rows in [i0, i1) (e.g. gravity times dt)."""
    for i in prange(i0, i1):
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
def kernel_sum_gradient(pos, mass, rho, count, index, kern, i0, i1, out):
    """Gradient of the kernel sum, ``grad C_i = sum_j (m_j/rho_j) grad_i W_ij`` [1/m]: zero in
    a uniform particle arrangement, pointing towards denser regions (used by particle shifting
    and free-surface normals)."""
    dim = pos.shape[1]
    for i in prange(i0, i1):
        for k in range(dim):
            out[i, k] = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r2 = _dist2(pos, i, j)
            f = mass[j] / rho[j] * kernel_f(math.sqrt(r2), kern)
            for k in range(dim):
                out[i, k] += f * (pos[i, k] - pos[j, k])


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def density_summation(pos, mass, count, index, kern, i0, i1, out):
    """Summation density ``rho_i = sum_j m_j W_ij`` including ``j = i`` (Eq. 3 with A = rho)
    [kg/m^3]; deficient near a free surface, where neighbours are missing."""
    w0 = kernel_w(0.0, kern)
    for i in prange(i0, i1):
        s = mass[i] * w0
        for n in range(count[i]):
            j = index[i, n]
            r2 = _dist2(pos, i, j)
            s += mass[j] * kernel_w(math.sqrt(r2), kern)
        out[i] = s


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def gradient_correction_matrix(pos, mass, rho, count, index, kern, i0, i1, out):
    """Kernel-gradient correction (Bonet & Lok 1999): ``out[i] = (M_i^T)^-1`` with the moment
    ``M_i = sum_j (m_j/rho_j) (r_j - r_i) (x) grad_i W_ij`` [-], shape (n, dim, dim), dim 2 or 3.

    With it :func:`gradient_corrected` is exact for linear fields at every particle, also where
    the kernel support is truncated (walls, free surface). A particle whose moment is singular
    (fewer than dim + 1 neighbours not on a line/plane) gets the identity.
    """
    dim = pos.shape[1]
    for i in prange(i0, i1):
        m = out[i]  # accumulate M^T in place: m[b, a] = M[a, b]
        for a_ in range(dim):
            for b in range(dim):
                m[a_, b] = 0.0
        for n in range(count[i]):
            j = index[i, n]
            f = mass[j] / rho[j] * kernel_f(math.sqrt(_dist2(pos, i, j)), kern)
            for a_ in range(dim):
                for b in range(dim):
                    m[b, a_] -= f * (pos[i, a_] - pos[j, a_]) * (pos[i, b] - pos[j, b])
        _invert_in_place(m, dim)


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
def gradient_corrected(pos, mass, rho, a, corr, count, index, kern, i0, i1, out):
    """Corrected gradient of a scalar, ``(grad A)_i = L_i . sum_j (m_j/rho_j)(A_j - A_i)
    grad_i W_ij`` with ``L = corr`` from :func:`gradient_correction_matrix`; exact for linear
    A [units of A / m]. Not antisymmetric: for diagnostics and interpolation, not pair forces."""
    dim = pos.shape[1]
    for i in prange(i0, i1):
        for k in range(dim):
            out[i, k] = 0.0
        for n in range(count[i]):
            j = index[i, n]
            f = mass[j] / rho[j] * kernel_f(math.sqrt(_dist2(pos, i, j)), kern) * (a[j] - a[i])
            for b in range(dim):
                g = f * (pos[i, b] - pos[j, b])
                for k in range(dim):
                    out[i, k] += corr[i, k, b] * g
