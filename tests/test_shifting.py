"""Particle shifting next to a free surface: with ``near_surface = "tangential"`` the shift of a
particle beside the surface loses its component towards the surface particles (Lind et al.
2012), keeps the component along the surface, and particles out of reach are untouched."""

from __future__ import annotations

import numpy as np

from helpers_lattice import build_table, square_lattice
from sphframe.kernels import Kernel
from sphframe_isph.steps import _tangential_near_surface

DX = 0.1


def test_tangential_shift_removes_the_part_towards_a_flat_surface():
    pos = square_lattice(12, DX)  # rows y = 0.05 ... 1.15; the top row is the free surface
    n = len(pos)
    kernel = Kernel("cubic_spline", 2, 1.3 * DX)
    pairs = build_table(pos, kernel.support, kernel=kernel).pairs(pos)
    top = pos[:, 1].max()
    surface = (np.abs(pos[:, 1] - top) < 1e-9).astype(float)
    grad = np.tile([0.7, -2.0], (n, 1))
    before = grad.copy()
    _tangential_near_surface(pairs, surface, 0, n, grad)
    centre = np.abs(pos[:, 0] - 0.55) < 0.11  # away from the lattice's side edges
    second = centre & (np.abs(pos[:, 1] - (top - DX)) < 1e-9)
    deep = pos[:, 1] < top - kernel.support - 1e-9
    # beside the surface: the vertical (towards-surface) part is gone, the tangential part kept
    np.testing.assert_allclose(grad[second, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(grad[second, 0], 0.7, rtol=1e-12)
    # surface particles themselves and particles out of the surface's reach are unchanged
    np.testing.assert_array_equal(grad[surface > 0.5], before[surface > 0.5])
    np.testing.assert_array_equal(grad[deep], before[deep])
