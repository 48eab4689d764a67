"""Quantities several steps need at the same positions, computed once per set of positions
through :meth:`sphframe.NeighbourList.derived`: the free-surface marks and the
gradient-correction matrices."""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
from numba import njit

from sphframe import FLUID, Kernel
from sphframe import operators as sph


def lattice_shepard(kernel, dx: float) -> float:
    """sum_j dx^dim W(|r_ij|) over a full square/cubic lattice (the interior kernel sum);
    computed once per kernel and spacing dx [m] (the marks ask for it every step)."""
    return _lattice_shepard(kernel.name, kernel.dim, float(kernel.h), float(dx))


@functools.lru_cache(maxsize=64)
def _lattice_shepard(name: str, dim: int, h: float, dx: float) -> float:
    kernel = Kernel(name, dim, h)
    reach = int(math.ceil(kernel.support / dx)) + 1
    offs = np.array(list(itertools.product(range(-reach, reach + 1), repeat=kernel.dim)), float)
    r = np.linalg.norm(offs * dx, axis=1)
    return float(np.sum(kernel.w(r)) * dx ** kernel.dim)


@njit(cache=True)
def mark_surface(shepard, threshold, i0, i1, flag):
    """flag[i] = 1 where the kernel sum is below ``threshold``, else 0 (i in [i0, i1))."""
    for i in range(i0, i1):
        flag[i] = 1.0 if shepard[i] < threshold else 0.0


def free_surface_marks(p, nbrs, ctx, threshold: float) -> np.ndarray:
    """Free-surface marks of the fluid particles (1.0 on the surface, 0.0 inside; boundary
    rows 0): the kernel sum sum_j (m_j/rho_j) W_ij over all neighbours (fluid and walls)
    below ``threshold`` times its value on a full lattice (Shao & Lo 2003's criterion on the
    kernel sum instead of the density). Shared by every step at the same positions."""
    a, b = p.ranges[FLUID]
    s0 = lattice_shepard(ctx.kernel, ctx.dx_m)

    def fill(flag):
        pairs = nbrs.pairs(p.position)
        shepard = nbrs.derived("shepard_sum", lambda: np.zeros(p.n),
                               lambda out: sph.shepard_sum(pairs, p.mass, p.density, a, b, out))
        mark_surface(shepard, threshold * s0, a, b, flag)

    return nbrs.derived(("free_surface", threshold), lambda: np.zeros(p.n), fill)


def correction_matrices(p, nbrs, max_gain: float) -> np.ndarray:
    """The gradient-correction matrices L_i of the fluid particles over all neighbours, with
    :func:`sphframe.operators.limit_correction`'s gain limit (n, dim, dim). Shared by the
    pressure projection and the corrected pressure gradient, which must use the same L."""
    a, b = p.ranges[FLUID]

    def fill(corr):
        pairs = nbrs.pairs(p.position)
        sph.gradient_correction_matrix(pairs, p.mass, p.density, a, b, 0, p.n, corr)
        sph.limit_correction(corr, max_gain, a, b)

    return nbrs.derived(("correction", max_gain), lambda: np.zeros((p.n, p.dim, p.dim)), fill)
