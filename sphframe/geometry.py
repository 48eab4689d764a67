"""Initial particle lattices for fluid blocks."""

from __future__ import annotations

import numpy as np

from .particles import FLUID


def block_shape(lo, hi, dx: float) -> tuple[int, ...]:
    """Particles per axis of a block [lo, hi] at spacing ``dx`` (cell-centred lattice)."""
    return tuple(max(1, int(round((b - a) / dx))) for a, b in zip(lo, hi))


def block_count(lo, hi, dx: float) -> int:
    """Number of particles :func:`fluid_block` makes (no arrays built)."""
    return int(np.prod(block_shape(lo, hi, dx), dtype=np.int64))


def fluid_block(lo, hi, dx: float, rho0: float, gravity, hydrostatic: bool) -> dict:
    """A cell-centred lattice filling [lo, hi] at spacing ``dx`` [m].

    Mass = rho0 dx^dim; with ``hydrostatic`` the pressure is rho0 |g_z| (z_top - z) [Pa], where z
    is the last axis and z_top the block's top (the free surface of a resting block).
    """
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    shape = block_shape(lo, hi, dx)
    axes = [lo[k] + (np.arange(n) + 0.5) * (hi[k] - lo[k]) / n for k, n in enumerate(shape)]
    grid = np.meshgrid(*axes, indexing="ij")
    pos = np.stack([g.ravel() for g in grid], axis=1)
    dim = pos.shape[1]
    pressure = np.zeros(len(pos))
    if hydrostatic:
        pressure = rho0 * max(0.0, -float(gravity[-1])) * (hi[-1] - pos[:, -1])
    return {"kind": FLUID, "position": pos, "mass": np.full(len(pos), rho0 * dx ** dim),
            "density": np.full(len(pos), rho0), "pressure": pressure}


def extend_hydrostatic(particles, rho0: float, gravity) -> None:
    """Give every boundary particle the pressure of its nearest fluid particle plus the
    hydrostatic difference, ``P = max(0, P_f + rho0 g . (r - r_f))`` [Pa], so a resting fluid
    starts in balance with its walls."""
    from scipy.spatial import cKDTree

    nf = particles.n_fluid
    if nf == 0 or nf == particles.n:
        return
    pos = particles.position
    _, near = cKDTree(pos[:nf]).query(pos[nf:])
    p = particles.pressure
    p[nf:] = np.maximum(0.0, p[near] + rho0 * (pos[nf:] - pos[near]) @ np.asarray(gravity, float))
