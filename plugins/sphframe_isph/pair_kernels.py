"""The compiled pair kernels of the ISPH scheme's own discretisations (paper Eqs. 7, 9, 20).

Shao & Lo (2003)'s Laplacian of the pressure equation (:func:`laplacian`,
:func:`laplacian_split`, :func:`laplacian_first_moment`, the coefficient
:func:`shao_lo_coefficient` that the projection's own loops use), Morris et al. (1997)'s
pairwise viscous term with his mirrored no-slip wall velocities (:func:`viscous_laplacian`,
:func:`viscous_pair`, :func:`pair_viscosity`, :func:`velocity_gradient_mirrored`) and XSPH
(:func:`xsph_velocity`). They follow the conventions of :mod:`sphframe.operators` (a pair
table ``pairs``, target rows ``[i0, i1)``, preallocated ``out``), and use only its public
helpers, so a plugin's own kernels can be written the same
way.
"""

from __future__ import annotations

import math

from numba import njit, prange

from sphframe.operators import FASTMATH
from sphframe.operators import pair_separation as _sep
from sphframe.operators import particle_vector as _vec
from sphframe.operators import store_vector as _store


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def velocity_gradient_mirrored(pairs, mass, rho, v, wall_distance, mirror_max, n_fluid, i0, i1,
                               out):
    """:func:`velocity_gradient` with Morris' no-slip velocities on the boundary particles
    (index >= ``n_fluid``): ``v_j = -min(d_j / d_i, mirror_max) v_i`` from ``wall_distance``
    d [m] (see :func:`viscous_laplacian`), so that the shear rate next to a wall is the one
    of a velocity vanishing on the wall surface [1/s]; ``out`` (n, dim, dim)."""
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = rij.shape[2]
    for i in prange(i0, i1):
        for a in range(dim):
            for b in range(dim):
                out[i, a, b] = 0.0
        di = max(wall_distance[i], 1e-300)
        for n in range(count[i]):
            j = index[i, n]
            f = mass[j] / rho[j] * fk[i, n]
            s = -1.0 - min(wall_distance[j] / di, mirror_max) if j >= n_fluid else 0.0
            for a in range(dim):
                dv = s * v[i, a] if j >= n_fluid else v[j, a] - v[i, a]
                for b in range(dim):
                    out[i, a, b] += f * dv * rij[i, n, b]


@njit(cache=True, inline="always")
def _shao_lo_coefficient(mj, rho_i, rho_j, f, r0, r1, r2, eta2):
    """K_ij = 8 m_j (r_ij . grad_i W_ij) / ((rho_i + rho_j)^2 (|r_ij|^2 + eta^2)) of Eq. 7."""
    d2 = r0 * r0 + r1 * r1 + r2 * r2
    rs = rho_i + rho_j
    return 8.0 * mj * f * d2 / (rs * rs * (d2 + eta2))


#: Public name for plugins' own compiled loops: ``shao_lo_coefficient(m_j, rho_i, rho_j, f,
#: r0, r1, r2, eta2)`` with f = (dW/dr)/r of the pair [1/(kg/m^3) / m^2 per unit of A].
shao_lo_coefficient = _shao_lo_coefficient


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def laplacian_split(pairs, mass, rho, a, eta2, i0, i1, diag, off):
    """The Shao & Lo (2003) Laplacian (Eq. 7) split for point-iterative solvers.

    With ``K_ij = 8 m_j (r_ij . grad_i W_ij) / ((rho_i + rho_j)^2 (|r_ij|^2 + eta^2))`` (< 0),
    writes ``diag_i = sum_j K_ij`` and ``off_i = sum_j K_ij A_j``, so that
    ``(div (1/rho grad A))_i = diag_i A_i - off_i``. ``eta2`` = eta^2 [m^2] (eta = 0.1 h).
    """
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = rij.shape[2]
    for i in prange(i0, i1):
        sd = 0.0
        so = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r0, r1, r2 = _sep(rij, i, n, dim)
            kij = _shao_lo_coefficient(mass[j], rho[i], rho[j], fk[i, n], r0, r1, r2, eta2)
            sd += kij
            so += kij * a[j]
        diag[i] = sd
        off[i] = so


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def laplacian_first_moment(pairs, mass, rho, grad, eta2, i0, i1, off):
    """Make :func:`laplacian_split` first-order consistent: ``off_i += sum_j K_ij grad_i . r_ij``
    with ``grad`` an estimate of grad A [units of A / m] (e.g. :func:`gradient_corrected`).

    ``diag_i A_i - off_i`` then discretises Eq. 7 applied to ``A_i - A_j - grad_i . r_ij``,
    which vanishes for a linear A also where the kernel support is truncated (free surface):
    there Eq. 7 alone reads a linear field as curved, because ``sum_j K_ij r_ij`` no longer
    cancels (after Schwaiger 2008; Fatehi & Manzari 2011). With a full, symmetric support the
    added term is zero.
    """
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = rij.shape[2]
    for i in prange(i0, i1):
        g0, g1, g2 = _vec(grad, i, dim)
        s = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r0, r1, r2 = _sep(rij, i, n, dim)
            kij = _shao_lo_coefficient(mass[j], rho[i], rho[j], fk[i, n], r0, r1, r2, eta2)
            s += kij * (g0 * r0 + g1 * r1 + g2 * r2)
        off[i] += s


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def laplacian(pairs, mass, rho, a, eta2, i0, i1, out):
    """``(div (1/rho grad A))_i`` by Eq. 7 [units of A / (kg/m^3) / m^2]."""
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = rij.shape[2]
    for i in prange(i0, i1):
        s = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r0, r1, r2 = _sep(rij, i, n, dim)
            s += _shao_lo_coefficient(mass[j], rho[i], rho[j], fk[i, n], r0, r1, r2,
                                      eta2) * (a[i] - a[j])
        out[i] = s


@njit(cache=True, inline="always")
def pair_viscosity(eta_i, eta_j, logarithmic):
    """The pair's viscosity in Morris' viscous term, as twice a mean of eta_i and eta_j [Pa s]:
    ``eta_i + eta_j`` (Morris et al. 1997), or with ``logarithmic`` twice the logarithmic
    mean ``(eta_j - eta_i) / ln(eta_j / eta_i)``, the exact flux viscosity of a viscosity
    varying exponentially between the two particles (0 if either is 0). The two agree to
    second order where eta varies smoothly; the logarithmic mean keeps the sharp drop of a
    yield-stress fluid's viscosity at a plug edge from holding the flow back (a Bingham
    channel's plug 6 % slow with it at 20 particles across, 17 % with the arithmetic mean)."""
    if not logarithmic:
        return eta_i + eta_j
    if eta_i <= 0.0 or eta_j <= 0.0:
        return 0.0
    q = eta_j / eta_i
    if abs(q - 1.0) < 1e-3:   # the series: the mean within (q - 1)^2 / 12 of the arithmetic
        return eta_i + eta_j
    return 2.0 * eta_i * (q - 1.0) / math.log(q)


@njit(cache=True, inline="always")
def viscous_pair(pairs, mass, rho, eta, eta2, wall_distance, mirror_max, logarithmic, n_fluid,
                 i, n):
    """The n-th pair of i in Morris' viscous term (:func:`viscous_laplacian`): ``(j, c, s)``
    with ``c = m_j eta_ij (r_ij . grad_i W_ij) / (rho_i rho_j (r_ij^2 + eta2))`` [1/s] (<= 0;
    the pair adds ``c (v_i - v_j)`` to the acceleration) and, for a mirrored boundary particle
    j (index >= n_fluid with ``mirror_max > 0``, viscosity eta_i), ``s = 1 + min(d_j/d_i,
    mirror_max)`` (the pair adds ``c s v_i``); ``s = 0`` otherwise. Shared by the explicit
    kernel and the implicit step's matrix, so that the two are one operator."""
    j = pairs.index[i, n]
    dim = pairs.rij.shape[2]
    r0, r1, r2 = _sep(pairs.rij, i, n, dim)
    rr = r0 * r0 + r1 * r1 + r2 * r2
    mirrored = j >= n_fluid and mirror_max > 0.0
    # a mirrored wall particle stands for the fluid's mirror image: its viscosity too
    eta_ij = pair_viscosity(eta[i], eta[i] if mirrored else eta[j], logarithmic)
    c = mass[j] * eta_ij * rr * pairs.f[i, n] / (rho[i] * rho[j] * (rr + eta2))
    s = 0.0
    if mirrored:
        s = 1.0 + min(wall_distance[j] / max(wall_distance[i], 1e-300), mirror_max)
    return j, c, s


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def viscous_laplacian(pairs, mass, rho, v, eta, eta2, wall_distance, mirror_max, logarithmic,
                      n_fluid, i0, i1, out):
    """Morris et al. (1997) viscous acceleration ``(1/rho div(eta grad v))_i = sum_j m_j
    eta_ij (r_ij . grad_i W_ij) / (rho_i rho_j (r_ij^2 + eta2)) (v_i - v_j)`` [m/s^2]
    into ``out`` (n, dim); ``eta`` [Pa s] per particle, ``eta_ij`` their
    :func:`pair_viscosity` (``eta_i + eta_j``, or twice their logarithmic mean with
    ``logarithmic``), ``eta2`` [m^2] the regularisation (0.01 h^2). With ``mirror_max > 0`` a
    boundary particle j (index >= n_fluid) takes Morris' no-slip velocity
    ``v_j = -min(d_j / d_i, mirror_max) v_i`` and the viscosity eta_i, with ``wall_distance``
    d [m] the distance from the wall surface (into the fluid for fluid particles, behind the
    surface for boundary ones), so that the velocity vanishes on the surface itself; with
    ``mirror_max = 0`` boundary particles keep their own velocity and viscosity."""
    dim = pairs.rij.shape[2]
    for i in prange(i0, i1):
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for n in range(pairs.count[i]):
            j, c, s = viscous_pair(pairs, mass, rho, eta, eta2, wall_distance, mirror_max,
                                   logarithmic, n_fluid, i, n)
            if s > 0.0:
                a0 += c * s * v[i, 0]
                a1 += c * s * v[i, 1] if dim > 1 else 0.0
                a2 += c * s * v[i, 2] if dim > 2 else 0.0
            else:
                a0 += c * (v[i, 0] - v[j, 0])
                a1 += c * (v[i, 1] - v[j, 1]) if dim > 1 else 0.0
                a2 += c * (v[i, 2] - v[j, 2]) if dim > 2 else 0.0
        out[i, 0] = a0
        if dim > 1:
            out[i, 1] = a1
        if dim > 2:
            out[i, 2] = a2


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def xsph_velocity(pairs, mass, rho, v, eps, i0, i1, j0, j1, out):
    """XSPH: ``v_i + eps sum_j 2 m_j/(rho_i + rho_j) (v_j - v_i) W_ij`` over neighbours j in
    ``[j0, j1)`` only (normally the fluid) [m/s]."""
    count, index, wk = pairs.count, pairs.index, pairs.w
    dim = v.shape[1]
    for i in prange(i0, i1):
        u0, u1, u2 = _vec(v, i, dim)
        s0 = s1 = s2 = 0.0
        for n in range(count[i]):
            j = index[i, n]
            if j < j0 or j >= j1:
                continue
            f = 2.0 * mass[j] / (rho[i] + rho[j]) * wk[i, n]
            w0_, w1_, w2_ = _vec(v, j, dim)
            s0 += f * (w0_ - u0)
            s1 += f * (w1_ - u1)
            s2 += f * (w2_ - u2)
        _store(out, i, dim, u0 + eps * s0, u1 + eps * s1, u2 + eps * s2)
