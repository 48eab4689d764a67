"""The implicit pressure step: an orthogonal (least-squares) projection solved in compiled code.

The pressure P minimises the kinetic energy left after the correction,

    P = argmin_P  sum_i m_i |v**_i - dt G_i(P)|^2 ,

where ``G_i(P) = (1/rho_i) L_i sum_j V_j (P_j - P_i) grad_i W_ij`` is the corrected gradient
that ``pressure_correction`` then applies, ``P = 0`` on free-surface particles and the boundary
pressures are affine maps of the fluid pressure (``PressureBoundary.pressure_map``,
boundary.py). Its optimality
condition ``B^T M (v**/dt - B P - g_e) = 0`` is the discrete pressure Poisson equation with the
divergence that is the exact adjoint of the gradient: the projection removes precisely the part
of v** that is a discrete pressure gradient, so it can never add kinetic energy, and the step
map about rest has no growing mode. Moving walls (a piston) enter its constraint as
``B^T M v = s . U_wall``, s the column sums of B (``PressureProjection._wall_flux``).

``B`` (the gradient as a sparse matrix over the fluid pressures, boundary maps folded in, with
the grid-scale penalty's row stacked as one more component of each entry) is assembled every
step in numba into reused arrays (:class:`sphframe.linalg.BlockRows`) and the normal equations
are solved by conjugate gradients (:func:`sphframe.linalg.solve_normal`), one pass over B per
iteration, warm-started from the last pressure, preconditioned by Jacobi plus an exact
coarse-space correction over square cells of side ``coarse_cell_over_dx`` (4 dx;
:mod:`sphframe.coarse`), or by Jacobi alone with ``coarse_cell_over_dx = 0``.

``formulation = "ppe"`` (the ``ppe`` scheme) solves instead the consistent pressure Poisson
equation sum_j K_ij (P_i - P_j - G_i(P) . r_ij) = D(v**)_i / dt, with Shao & Lo's K_ij and the
corrected difference divergence D: zero for a uniform velocity at a free surface too, so waves
and free fall come out right, but not an orthogonal projection, so it can add energy. Its
matrix has B's rows with one scalar per entry and is solved by BiCGSTAB
(:class:`sphframe.linalg.BiCGStabSolver`).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from sphframe import CaseError, Operator, Param, StepFailed
from sphframe import operators as sph
from sphframe.coarse import CoarseSpace, geometric_groups
from sphframe.linalg import BiCGStabSolver, BlockRows, NormalSolver

from . import boundary
from . import pair_kernels as pk
from .sbp import NCOL, SurfaceCorrection
from .shared import MAX_CORRECTION_GAIN, PRESSURE_GRADIENT
from .surface import correction_matrices, free_surface_marks


@njit(cache=True)
def _map_csr(rows, cols, weights, offset_rows, offset, mcols, mw, moff, cursor):
    """Add one boundary's pressure map to the per-particle map (ptr must hold its counts)."""
    for k in range(offset_rows.shape[0]):
        moff[offset_rows[k]] = offset[k]
    for k in range(rows.shape[0]):
        r = rows[k]
        s = cursor[r]
        mcols[s] = cols[k]
        mw[s] = weights[k]
        cursor[r] = s + 1


@njit(cache=True)
def _map_count(rows, ptr):
    for k in range(rows.shape[0]):
        ptr[rows[k] + 1] += 1


@njit(cache=True, parallel=True)
def _row_sizes(pairs, nf, map_ptr, indptr):
    """Entries of each fluid row of B: the self term, each fluid neighbour, and each fluid
    pressure a boundary neighbour's map reads."""
    count, index = pairs.count, pairs.index
    for i in prange(nf):
        s = 1
        for n in range(count[i]):
            j = index[i, n]
            s += 1 if j < nf else map_ptr[j + 1] - map_ptr[j]
        indptr[i + 1] = s


@njit(cache=True)
def _prefix(indptr):
    indptr[0] = 0
    for i in range(indptr.shape[0] - 1):
        indptr[i + 1] += indptr[i]


@njit(cache=True, parallel=True)
def _assemble_gradient_rows(pairs, mass, rho, corr, nf, map_ptr, map_cols, map_w, map_off,
                            penalty, indptr, indices, values, g_offset):
    """Fill B's rows (see :func:`_row_sizes`) and the gradient of the boundary offsets.

    Each entry holds the dim components of the gradient and, as one more component, the row
    of ``penalty * (I - S)`` (``penalty`` (nf,) [1/(kg/m^3 m)]; zero on boundary entries), so
    that B^T W B is the projection's matrix with the grid-scale penalty already in it."""
    count, index, rij, fk, wk, w0 = pairs.count, pairs.index, pairs.rij, pairs.f, pairs.w, pairs.w0
    dim = rij.shape[2]
    for i in prange(nf):
        e0 = indptr[i]
        e = e0 + 1
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = sph.tensor_entries(corr, i, dim)
        ok, ia, ib0, ib1, ib2 = _interpolation(pairs, mass, rho, nf, i)
        pen = penalty[i] if ok else 0.0
        s0 = s1 = s2 = 0.0
        o0 = o1 = o2 = 0.0
        for n in range(count[i]):
            j = index[i, n]
            f = mass[j] / (rho[j] * rho[i]) * fk[i, n]
            r0, r1, r2 = sph.pair_separation(rij, i, n, dim)
            g0 = f * (c00 * r0 + c01 * r1 + c02 * r2)
            g1 = f * (c10 * r0 + c11 * r1 + c12 * r2)
            g2 = f * (c20 * r0 + c21 * r1 + c22 * r2)
            s0 -= g0
            s1 -= g1
            s2 -= g2
            if j < nf:
                indices[e] = j
                values[e, 0] = g0
                values[e, 1] = g1
                if dim > 2:
                    values[e, 2] = g2
                values[e, dim] = -pen * mass[j] / rho[j] * wk[i, n] * (
                    ia - ib0 * r0 - ib1 * r1 - ib2 * r2)
                e += 1
            else:
                for k in range(map_ptr[j], map_ptr[j + 1]):
                    w = map_w[k]
                    indices[e] = map_cols[k]
                    values[e, 0] = g0 * w
                    values[e, 1] = g1 * w
                    if dim > 2:
                        values[e, 2] = g2 * w
                    values[e, dim] = 0.0
                    e += 1
                o = map_off[j]
                o0 += g0 * o
                o1 += g1 * o
                o2 += g2 * o
        indices[e0] = i
        values[e0, 0] = s0
        values[e0, 1] = s1
        if dim > 2:
            values[e0, 2] = s2
        values[e0, dim] = pen * (1.0 - mass[i] / rho[i] * w0 * ia)
        g_offset[i, 0] = o0
        g_offset[i, 1] = o1
        if dim > 2:
            g_offset[i, 2] = o2


@njit(cache=True, parallel=True)
def _assemble_ppe(pairs, mass, rho, corr, nf, map_ptr, map_cols, map_w, map_off, eta2, indptr,
                  indices, values, l_const):
    """Fill the consistent Laplacian of ``formulation = "ppe"`` in B's row layout (see
    :func:`_row_sizes`): row i is sum_j K_ij (P_i - P_j - (L_i grad P)_i . r_ij), K_ij Shao &
    Lo's coefficient, L_i grad P the corrected gradient (the one pressure_correction applies),
    boundary pressures through their maps; ``l_const`` gets the maps' offsets' part. Exact
    (zero) for a linear pressure also where the free surface or a wall truncates the kernel."""
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = rij.shape[2]
    for i in prange(nf):
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = sph.tensor_entries(corr, i, dim)
        # c_i = sum_j K_ij r_ij, the first moment the corrected gradient's term removes
        m0 = m1 = m2 = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r0, r1, r2 = sph.pair_separation(rij, i, n, dim)
            k = pk.shao_lo_coefficient(mass[j], rho[i], rho[j], fk[i, n], r0, r1, r2, eta2)
            m0 += k * r0
            m1 += k * r1
            m2 += k * r2
        e0 = indptr[i]
        e = e0 + 1
        diag = 0.0
        const = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r0, r1, r2 = sph.pair_separation(rij, i, n, dim)
            k = pk.shao_lo_coefficient(mass[j], rho[i], rho[j], fk[i, n], r0, r1, r2, eta2)
            f = mass[j] / rho[j] * fk[i, n]   # V_j L_i grad_i W_ij, dotted with c_i:
            cg = f * (m0 * (c00 * r0 + c01 * r1 + c02 * r2)
                      + m1 * (c10 * r0 + c11 * r1 + c12 * r2)
                      + m2 * (c20 * r0 + c21 * r1 + c22 * r2))
            diag += k + cg   # the self entries of K and of -c_i . grad
            if j < nf:
                indices[e] = j
                values[e, 0] = -k - cg
                e += 1
            else:
                for q in range(map_ptr[j], map_ptr[j + 1]):
                    indices[e] = map_cols[q]
                    values[e, 0] = (-k - cg) * map_w[q]
                    e += 1
                const += (-k - cg) * map_off[j]
        indices[e0] = i
        values[e0, 0] = diag
        l_const[i] = const


@njit(cache=True, parallel=True)
def _ppe_rhs(pairs, mass, rho, corr, vel, wall_dv, nf, inv_dt, l_const, out):
    """(1/dt) D(v**) - l_const, D the corrected difference divergence
    sum_j V_j (u_j - u_i) . L_i grad_i W_ij over the fluid neighbours, plus the same sum with
    the plain kernel gradient V_j grad_i W_ij over the boundary neighbours: L_i, built for the
    fluid's truncated support at a front, turned the floor's vertical kernel gradient into a
    horizontal source there (the dam break's tip ran at 7 m/s, 1.5x the shallow-water front
    speed). A boundary particle counts with its velocity plus ``wall_dv`` (g dt): the part of
    v** that the static walls' hydrostatic pressure removes, so a fluid at rest has no
    source."""
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = rij.shape[2]
    for i in prange(nf):
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = sph.tensor_entries(corr, i, dim)
        s = 0.0
        for n in range(count[i]):
            j = index[i, n]
            r0, r1, r2 = sph.pair_separation(rij, i, n, dim)
            f = mass[j] / rho[j] * fk[i, n]
            if j < nf:
                g0 = f * (c00 * r0 + c01 * r1 + c02 * r2)
                g1 = f * (c10 * r0 + c11 * r1 + c12 * r2)
                g2 = f * (c20 * r0 + c21 * r1 + c22 * r2)
            else:
                g0, g1, g2 = f * r0, f * r1, f * r2
            extra = 0.0 if j < nf else 1.0
            d0 = vel[j, 0] + extra * wall_dv[0] - vel[i, 0]
            d1 = vel[j, 1] + extra * wall_dv[1] - vel[i, 1] if dim > 1 else 0.0
            d2 = vel[j, 2] + extra * wall_dv[2] - vel[i, 2] if dim > 2 else 0.0
            s += g0 * d0 + g1 * d1 + g2 * d2
        out[i] = s * inv_dt - l_const[i]


@njit(cache=True, parallel=True)
def _wall_velocity(pairs, mass, rho, vel, nf, out, top):
    """out[k, d]: the velocity component d of the boundaries beside fluid particle k [m/s], an
    average over its boundary neighbours j weighted by |V_j dW/dx_d|, the weight of each
    in k's truncated support along d: beside a paddle and the floor, the x-component is the
    paddle's and the y-component the floor's. Zero with no boundary neighbour. Returns the
    largest |out| (zero: every boundary in reach is at rest); ``top`` (nf,) is scratch."""
    count, index, rij, fk = pairs.count, pairs.index, pairs.rij, pairs.f
    dim = rij.shape[2]
    for k in prange(nf):
        s0 = s1 = s2 = w0 = w1 = w2 = 0.0
        for n in range(count[k]):
            j = index[k, n]
            if j < nf:
                continue
            r0, r1, r2 = sph.pair_separation(rij, k, n, dim)
            f = abs(mass[j] / rho[j] * fk[k, n])
            a0, a1, a2 = f * abs(r0), f * abs(r1), f * abs(r2)
            w0 += a0
            w1 += a1
            w2 += a2
            s0 += a0 * vel[j, 0]
            s1 += a1 * vel[j, 1]
            if dim > 2:
                s2 += a2 * vel[j, 2]
        out[k, 0] = s0 / w0 if w0 > 0.0 else 0.0
        out[k, 1] = s1 / w1 if w1 > 0.0 else 0.0
        m = max(abs(out[k, 0]), abs(out[k, 1]))
        if dim > 2:
            out[k, 2] = s2 / w2 if w2 > 0.0 else 0.0
            m = max(m, abs(out[k, 2]))
        top[k] = m
    return top.max() if nf > 0 else 0.0


@njit(cache=True)
def _subtract_flux(c, sums, wall_u, inv_dt, mask):
    """c_k -= (sum_i m_i B_ik) . U_k / dt: the constraint B^T M v = (column sums) . U_wall,
    which a fluid moving rigidly with its walls meets exactly (see PressureProjection.
    _wall_flux)."""
    dim = wall_u.shape[1]
    for k in range(c.shape[0]):
        if mask[k] != 0:
            s = 0.0
            for d in range(dim):
                s += sums[k, d] * wall_u[k, d]
            c[k] -= s * inv_dt


@njit(cache=True)
def _interpolation(pairs, mass, rho, nf, i):
    """Coefficients (ok, a, b) of S, the linear-exact kernel interpolation at fluid particle
    i over its fluid neighbours: S_ij = V_j W_ij (a + b . (r_j - r_i)), so that
    sum_j S_ij = 1 and sum_j S_ij (r_j - r_i) = 0. ok is False where the moments are
    singular (a droplet): that particle's row of I - S is then left empty."""
    count, index, rij, wk, w0 = pairs.count, pairs.index, pairs.rij, pairs.w, pairs.w0
    dim = rij.shape[2]
    m0 = mass[i] / rho[i] * w0
    m10 = m11 = m12 = 0.0
    q00 = q01 = q02 = q11 = q12 = q22 = 0.0
    for n in range(count[i]):
        j = index[i, n]
        if j >= nf:
            continue
        vw = mass[j] / rho[j] * wk[i, n]
        r0, r1, r2 = sph.pair_separation(rij, i, n, dim)
        d0, d1, d2 = -r0, -r1, -r2
        m0 += vw
        m10 += vw * d0
        m11 += vw * d1
        m12 += vw * d2
        q00 += vw * d0 * d0
        q01 += vw * d0 * d1
        q02 += vw * d0 * d2
        q11 += vw * d1 * d1
        q12 += vw * d1 * d2
        q22 += vw * d2 * d2
    u0 = u1 = u2 = 0.0
    if dim == 2:  # b = -Q^-1 m1 a, a = 1 / (m0 - m1 . Q^-1 m1)
        det = q00 * q11 - q01 * q01
        ok = det > 1e-12 * (q00 + q11) * (q00 + q11)
        if ok:
            u0 = (q11 * m10 - q01 * m11) / det
            u1 = (q00 * m11 - q01 * m10) / det
    else:
        c00 = q11 * q22 - q12 * q12
        c01 = q02 * q12 - q01 * q22
        c02 = q01 * q12 - q02 * q11
        det = q00 * c00 + q01 * c01 + q02 * c02
        tr = q00 + q11 + q22
        ok = det > 1e-12 * tr * tr * tr
        if ok:
            c11 = q00 * q22 - q02 * q02
            c12 = q01 * q02 - q00 * q12
            c22 = q00 * q11 - q01 * q01
            u0 = (c00 * m10 + c01 * m11 + c02 * m12) / det
            u1 = (c01 * m10 + c11 * m11 + c12 * m12) / det
            u2 = (c02 * m10 + c12 * m11 + c22 * m12) / det
    den = m0 - (u0 * m10 + u1 * m11 + u2 * m12) if ok else 0.0
    if not (ok and den > 1e-12 * m0):
        return False, 0.0, 0.0, 0.0, 0.0
    a = 1.0 / den
    return True, a, -u0 * a, -u1 * a, -u2 * a


@njit(cache=True)
def _target(vel, g_offset, inv_dt, nf, out):
    """v** / dt - G(offsets): what B P must match [Pa m^2/kg / m = m/s^2]; the penalty
    component's target is zero."""
    dim = vel.shape[1]
    for i in range(nf):
        for k in range(dim):
            out[i, k] = vel[i, k] * inv_dt - g_offset[i, k]
        out[i, dim] = 0.0


@njit(cache=True, parallel=True)
def _acceleration(indptr, indices, values, x, mask, g_offset, nf, out):
    """out_i = (B x)_i + G_i(offsets): the pressure acceleration (1/rho) grad P [m/s^2] with
    the very gradient the projection solved with."""
    dim = out.shape[1]
    for i in prange(nf):
        for k in range(dim):
            out[i, k] = g_offset[i, k]
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            if mask[j] != 0:
                for k in range(dim):
                    out[i, k] += values[e, k] * x[j]


@njit(cache=True)
def _penalty_scale(rho, scale, nf, out):
    """sqrt(beta) / (rho h) per row: weighted by m, the penalty beta m/(rho h)^2 |(I-S)P|^2."""
    for i in range(nf):
        out[i] = scale / rho[i]


@njit(cache=True)
def _unknowns(surface, count, min_neighbours, nf, mask):
    for i in range(nf):
        mask[i] = 0 if (surface[i] > 0.5 or count[i] < min_neighbours) else 1


@njit(cache=True)
def _store_pressure(x, mask, nf, n, map_ptr, map_cols, map_w, map_off, pressure):
    for i in range(nf):
        pressure[i] = x[i] if mask[i] else 0.0
    for j in range(nf, n):
        s = map_off[j]
        for k in range(map_ptr[j], map_ptr[j + 1]):
            s += map_w[k] * pressure[map_cols[k]]
        pressure[j] = s


class PressureProjection(Operator):
    """Implicit pressure (not in the paper; the default scheme's): the orthogonal projection
    P = argmin sum_i m_i |v**_i - dt (1/rho grad P)_i|^2 with the corrected gradient of
    ``pressure_correction``, P = 0 on free-surface particles and boundary pressures from their
    boundaries' affine maps (tank: ``wall_pressure = "static"``). Solved each step in compiled
    code by Jacobi-preconditioned conjugate gradients on the normal equations, warm-started from
    the last pressure, to the relative residual ``rtol``; a solve that does not reach it within
    ``max_iterations`` stops the run. ``formulation = "ppe"``: the consistent Poisson equation
    instead (module docstring), by BiCGSTAB. See docs/method.md."""

    params = {
        "free_surface_threshold": Param(0.95, "kernel sum / interior value below which a fluid "
                                             "particle is on the free surface (P = 0)", gt=0.0,
                                        le=1.0),
        "min_neighbours": Param(6, "a fluid particle with fewer neighbours (a splash droplet) "
                                   "is treated as free surface: P = 0, it moves ballistically",
                                int, ge=0),
        "smoothing": Param(0.1, "weight beta of the penalty beta m/(rho h)^2 |(I - S) P|^2 on "
                       "grid-scale pressure oscillations (S: linear-exact interpolation), "
                       "which the corrected gradient cannot see; zero on linear pressure, so "
                       "rest stays exact; 0 = the plain projection (far slower to solve)",
                       ge=0.0),
        "formulation": Param("orthogonal", "'orthogonal': the least-kinetic-energy projection "
                             "(cannot add energy; its divergence is wrong at a moving free "
                             "surface); 'ppe': the consistent pressure Poisson equation "
                             "sum K (P_i - P_j - grad P . r) = D(v**)/dt with the corrected "
                             "divergence (right at a free surface, not energy-stable): "
                             "docs/method.md", str, choices=("orthogonal", "ppe")),
        "surface_correction": Param(True, "change the gradient rows next to the free surface "
                                    "by the least amount that makes its divergence exact for "
                                    "uniform and linear velocities there (summation by parts; "
                                    "2-D only, ignored in 3-D; orthogonal formulation; it needs "
                                    "scheme.pressure_gradient = 'projection'): docs/method.md",
                                    bool),
        "surface_band_tolerance": Param(1e-3, "a column whose sum exceeds this times the "
                                        "interior first moment / dx starts the corrected band",
                                        gt=0.0),
        "surface_correction_regularisation": Param(
            1e-5, "weight of the changes' size against the column conditions (relative to "
            "each column's own scale): keeps the correction's system positive definite where "
            "a column's conditions cannot all be met, as at a wall", gt=0.0, le=1.0),
        "surface_correction_rtol": Param(1e-6, "relative residual of the correction's column "
                                         "conditions at which its solver stops", gt=0.0,
                                         le=1.0),
        "surface_correction_max_iterations": Param(15, "the correction's solver iterations "
                                                   "a step at most, going on from the last "
                                                   "step's multipliers (fewer leave part of "
                                                   "the defect, never a wrong rest state; "
                                                   "twice as many in a step where the last "
                                                   "multipliers mislead it)", int, ge=0),
        "rtol": Param(1e-4, "relative residual at which the solver stops: |c - A P| / |c| of "
                            "the normal equations, or |b - L P| / |b| of the Poisson equation "
                            "('ppe' needs 1e-6, as the ppe scheme sets)", gt=0.0, le=0.1),
        "max_iterations": Param(5000, "solver iterations at most; more stops the run", int,
                                ge=1),
        "coarse_cell_over_dx": Param(4.0, "'orthogonal' only: side of the square cells [dx] "
                                     "whose unknowns form one group of the two-level "
                                     "preconditioner's coarse space (sphframe.coarse); "
                                     "0 = Jacobi alone", ge=0.0),
    }
    shared_params = {"pressure_gradient": PRESSURE_GRADIENT,
                     "max_correction_gain": MAX_CORRECTION_GAIN}
    reads = ("position", "density", "mass", "pressure", "velocity")
    writes = ("pressure", "free_surface", "pressure_acceleration")
    declares = {"free_surface": 1, "pressure_acceleration": "dim"}
    report_keys = ("iterations", "residual")

    def __init__(self, *, params, ctx):
        super().__init__(params=params, ctx=ctx)
        # 3-D: the plain projection (docs/method.md)
        self.sbp = (params["surface_correction"] and params["formulation"] == "orthogonal"
                    and ctx.dim == 2)
        # the projection is orthogonal only for the gradient that the velocity update applies
        need = (("corrected",) if params["formulation"] == "ppe"
                else ("projection",) if self.sbp else ("corrected", "projection"))
        gradient = params["pressure_gradient"]
        self.fill_acceleration = gradient == "projection"
        if gradient not in need:
            raise CaseError(ctx.source, "scheme.pressure_gradient",
                            f"value {gradient!r}: the pressure_projection step needs "
                            + " or ".join(repr(n) for n in need)
                            + (" (its surface_correction changes the gradient)" if self.sbp
                               else ""))
        if "pressure_correction" not in ctx.steps:
            raise CaseError(ctx.source, "scheme.steps",
                            "the pressure_projection step needs a pressure_correction step "
                            "after it, to apply the pressure it solves for")
        if self.sbp and ctx.period_m is not None and np.any(ctx.period_m > 0):
            # its column moments use absolute positions, which jump at a seam
            raise CaseError(ctx.source, "steps.pressure_projection.surface_correction",
                            "value true: the surface correction does not work across a "
                            "periodic seam yet; with [periodic] use scheme.name = "
                            "'projection' (or set surface_correction = false)")
        if self.sbp:  # the correction's solver too, in run.log and summary.json
            self.report_keys = self.report_keys + ("sbp_iterations", "sbp_residual")
        self._last = (0, 0.0, 0, 0.0)

    def setup(self, p):
        for b in self.ctx.boundaries.items:
            if not boundary.has_pressure_map(b):
                raise CaseError(self.ctx.source, f"boundaries.{b.name}",
                                "the pressure_projection step needs boundaries whose pressure "
                                "is an affine map of the fluid pressure (a tank: "
                                "wall_pressure = 'static')")
        nf, n, dim = p.n_fluid, p.n, p.dim
        self.ppe = self.p["formulation"] == "ppe"
        if self.ppe:  # the Poisson matrix: B's rows, one scalar per entry
            self.M = BlockRows(nf, nf, 1, nf * 24)
            self.ppe_solver = BiCGStabSolver(nf)
            self.l_const = np.zeros(nf)
            self.gravity = np.zeros(3)
            self.gravity[:dim] = self.ctx.gravity_m_s2
            self.wall_dv = np.zeros(3)
        else:  # B: one component per gradient direction, one for the grid-scale penalty
            self.M = BlockRows(nf, nf, dim + 1, nf * 24)
            self.solver = NormalSolver(nf, nf, dim + 1)
            self.coarse = CoarseSpace(nf) if self.p["coarse_cell_over_dx"] > 0 else None
            self.penalty = np.zeros(nf)
            self.target = np.zeros((nf, dim + 1))
            self.g_offset = np.zeros((nf, dim))
            # moving walls (a paddle): their velocity beside each column, B's column sums
            self.wall_u = np.zeros((nf, dim))
            self.col_sums = np.zeros((nf, dim))
            self.unit = np.zeros((nf, dim + 1))
            self.sum_d = np.zeros(nf)
            self.wall_top = np.zeros(nf)
        if self.sbp:
            self.correction = SurfaceCorrection(nf, nf * 24)
            # a particle field, so that the particle sort carries them along (not in frames:
            # the VTU writer skips fields of 5 components)
            p.declare("surface_multipliers", NCOL)
        self.mask = np.zeros(nf, dtype=np.int8)
        self.x = np.zeros(nf)
        self.c = np.zeros(nf)
        self.map_ptr = np.zeros(n + 1, dtype=np.int64)
        self.map_off = np.zeros(n)
        self.map_cursor = np.zeros(n, dtype=np.int64)
        self.map_cols = np.zeros(16, dtype=np.int64)
        self.map_w = np.zeros(16)

    def _boundary_map(self, p, nbrs):
        """All boundary pressure maps as one per-particle CSR map (rows: particles)."""
        maps = []
        for b, pmap in boundary.pressure_maps(self.ctx.boundaries, p, nbrs):
            if pmap is None:
                raise CaseError(self.ctx.source, f"boundaries.{b.name}",
                                "gives no pressure map now (pressure_projection needs one)")
            maps.append(pmap)
        self.map_ptr[:] = 0
        self.map_off[:] = 0.0
        for m in maps:
            _map_count(m.rows, self.map_ptr)
        _prefix(self.map_ptr)
        self.map_cursor[:] = self.map_ptr[:-1]
        nnz = int(self.map_ptr[-1])
        if nnz > self.map_cols.shape[0]:
            self.map_cols = np.zeros(nnz * 5 // 4 + 16, dtype=np.int64)
            self.map_w = np.zeros(nnz * 5 // 4 + 16)
        for m in maps:
            _map_csr(m.rows, m.cols, m.weights, m.offset_rows, m.offset, self.map_cols,
                     self.map_w, self.map_off, self.map_cursor)

    def initial_fields(self, p, nbrs):
        nf = p.n_fluid
        p["free_surface"][:nf] = free_surface_marks(p, nbrs, self.ctx,
                                                    self.p["free_surface_threshold"])[:nf]

    def __call__(self, p, nbrs, dt):
        nf, n = p.n_fluid, p.n
        pairs = nbrs.pairs(p.position)
        surface = free_surface_marks(p, nbrs, self.ctx, self.p["free_surface_threshold"])
        corr = correction_matrices(p, nbrs, self.p["max_correction_gain"])
        p["free_surface"][:nf] = surface[:nf]
        self._boundary_map(p, nbrs)
        M = self.M  # both matrices have a row per fluid particle: self, fluid, mapped entries
        _row_sizes(pairs, nf, self.map_ptr, M.indptr)
        _prefix(M.indptr)
        M.reserve(int(M.indptr[-1]))
        _unknowns(surface, pairs.count, self.p["min_neighbours"], nf, self.mask)
        self.x[:] = p.pressure[:nf]  # warm start (carrying it forward at its rate: 17 % more)
        sbp = (0, 0.0)
        if self.ppe:
            it, res = self._solve_ppe(p, pairs, corr, dt)
        else:
            it, res, sbp = self._solve_orthogonal(p, pairs, corr, dt)
        self._last = (it, res) + sbp
        if not res <= self.p["rtol"]:
            raise StepFailed(f"pressure_projection did not converge: relative residual "
                             f"{res:.3e} after {it} iterations (rtol {self.p['rtol']:g}, "
                             f"max_iterations {self.p['max_iterations']})")
        _store_pressure(self.x, self.mask, nf, n, self.map_ptr, self.map_cols, self.map_w,
                        self.map_off, p.pressure)
        if self.fill_acceleration:  # what pressure_correction applies, when it asks for it
            _acceleration(M.indptr, M.indices, M.values, self.x, self.mask, self.g_offset, nf,
                          p["pressure_acceleration"])
        return p

    def _assemble_orthogonal(self, p, pairs, corr, dt):
        """Fill B (self.M), the boundary offsets' gradient and the target v**/dt - G(offsets)."""
        nf, B = p.n_fluid, self.M
        _penalty_scale(p.density, self.p["smoothing"] ** 0.5 / self.ctx.h_m, nf, self.penalty)
        _assemble_gradient_rows(pairs, p.mass, p.density, corr, nf, self.map_ptr,
                                self.map_cols, self.map_w, self.map_off, self.penalty,
                                B.indptr, B.indices, B.values, self.g_offset)
        _target(p.velocity, self.g_offset, 1.0 / dt, nf, self.target)
        if self.sbp:
            it, res, _ = self.correction(B, pairs, p.mass, p.density, p.position, self.mask,
                                         self.ctx.dx_m, self.p["surface_band_tolerance"],
                                         self.p["surface_correction_regularisation"],
                                         self.p["surface_correction_rtol"],
                                         self.p["surface_correction_max_iterations"],
                                         p["surface_multipliers"][:nf])
            return it, res
        return 0, 0.0

    def _solve_orthogonal(self, p, pairs, corr, dt):
        nf, B = p.n_fluid, self.M
        sbp = self._assemble_orthogonal(p, pairs, corr, dt)
        weight = p.mass[:nf]
        self.solver.rhs(B, weight, self.target, self.mask, self.c)
        if _wall_velocity(pairs, p.mass, p.density, p.velocity, nf, self.wall_u,
                          self.wall_top) > 0.0:
            self._wall_flux(B, weight, dt)
        if self.coarse is not None:
            ng = geometric_groups(p.position[:nf], self.mask,
                                  self.p["coarse_cell_over_dx"] * self.ctx.dx_m, self.coarse)
            self.coarse.build(B, weight, self.mask, ng)
        it, res = self.solver.solve(B, weight, self.c, self.x, self.mask, self.p["rtol"],
                                    self.p["max_iterations"], self.coarse)
        return it, res, sbp

    def _wall_flux(self, B, weight, dt):
        """Moving walls. B^T M v = 0 holds v.n = 0 on every wall, its natural boundary
        condition; a paddle needs v.n = U.n. The column sums s_k = sum_i m_i B_ik are B^T M
        of a uniform unit velocity: nonzero where a wall truncates k's support (the free
        surface's are zeroed by the surface correction), and s_k . U is the flux a wall
        moving at U pushes through column k. So B^T M v = s_k . U_k (U_k: _wall_velocity),
        and a fluid moving rigidly with its walls needs no pressure. Two passes over B."""
        for d in range(self.unit.shape[1] - 1):
            self.unit[:] = 0.0
            self.unit[:, d] = 1.0
            self.solver.rhs(B, weight, self.unit, self.mask, self.sum_d)
            self.col_sums[:, d] = self.sum_d
        _subtract_flux(self.c, self.col_sums, self.wall_u, 1.0 / dt, self.mask)

    def _solve_ppe(self, p, pairs, corr, dt):
        nf, L = p.n_fluid, self.M
        _assemble_ppe(pairs, p.mass, p.density, corr, nf, self.map_ptr, self.map_cols,
                      self.map_w, self.map_off, (0.1 * self.ctx.h_m) ** 2, L.indptr, L.indices,
                      L.values, self.l_const)
        np.multiply(self.gravity, dt, out=self.wall_dv)
        _ppe_rhs(pairs, p.mass, p.density, corr, p.velocity, self.wall_dv, nf, 1.0 / dt,
                 self.l_const, self.c)
        return self.ppe_solver.solve(L, self.c, self.x, self.mask, self.p["rtol"],
                                     self.p["max_iterations"])

    def report(self):
        return self._last[:len(self.report_keys)]
