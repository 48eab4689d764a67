"""Smoothing kernels: normalisation, support, smoothness and the F = (dW/dr)/r convention."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphframe.kernels import KERNEL_NAMES, SUPPORT_OVER_H, Kernel, kernel_f, kernel_w

NAMES = ("cubic_spline", "wendland_c2")
H = 0.13  # any h works; 1.3 * dx with dx = 0.1, as in the operator tests


def w(r, kern):
    return np.array([kernel_w(float(x), kern) for x in np.ravel(r)]).reshape(np.shape(r))


def f(r, kern):
    return np.array([kernel_f(float(x), kern) for x in np.ravel(r)]).reshape(np.shape(r))


def radial_integral(kern, h, dim):
    """int W dV as a radial integral. Both kernels are piecewise polynomials in r with a break
    at r = h, so Gauss-Legendre on [0, h] and [h, 2h] is exact up to round-off."""
    x, wt = np.polynomial.legendre.leggauss(12)
    shell = {2: lambda r: 2.0 * math.pi * r, 3: lambda r: 4.0 * math.pi * r * r}[dim]
    total = 0.0
    for a, b in ((0.0, h), (h, 2.0 * h)):
        r = 0.5 * (b - a) * x + 0.5 * (a + b)
        total += 0.5 * (b - a) * np.sum(wt * w(r, kern) * shell(r))
    return total


def test_both_kernels_are_registered():
    assert set(NAMES) <= set(KERNEL_NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_support_is_two_h(name):
    assert SUPPORT_OVER_H == 2.0
    assert Kernel(name, 2, H).support == pytest.approx(2.0 * H, rel=1e-15)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("dim", (2, 3))
def test_radial_integral_of_w_is_one(name, dim):
    k = Kernel(name, dim, H)
    assert radial_integral(k.tuple, H, dim) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_plane_quadrature_of_w_is_one(name):
    # Cartesian midpoint rule over the plane: exercises W through |r| of 2-D points, not just
    # the radial formula (midpoint error ~1e-5 at this resolution, well inside 1e-3).
    k = Kernel(name, 2, H)
    m = 400
    step = 4.0 * H / m
    c = -2.0 * H + (np.arange(m) + 0.5) * step
    x, y = np.meshgrid(c, c, indexing="ij")
    total = k.w(np.hypot(x, y)).sum() * step * step
    assert total == pytest.approx(1.0, abs=1e-3)


def test_cubic_3d_space_quadrature_is_one():
    k = Kernel("cubic_spline", 3, H)
    m = 80
    step = 4.0 * H / m
    c = -2.0 * H + (np.arange(m) + 0.5) * step
    x, y, z = np.meshgrid(c, c, c, indexing="ij")
    total = k.w(np.sqrt(x * x + y * y + z * z)).sum() * step ** 3
    assert total == pytest.approx(1.0, abs=1e-3)


def test_cubic_peak_values_match_textbook_normalisation():
    for dim, alpha in ((1, 2.0 / 3.0), (2, 10.0 / (7.0 * math.pi)), (3, 1.0 / math.pi)):
        k = Kernel("cubic_spline", dim, H)
        assert kernel_w(0.0, k.tuple) == pytest.approx(alpha / H ** dim, rel=1e-14)


def test_wendland_peak_values_match_textbook_normalisation():
    for dim, alpha in ((2, 7.0 / (4.0 * math.pi)), (3, 21.0 / (16.0 * math.pi))):
        k = Kernel("wendland_c2", dim, H)
        assert kernel_w(0.0, k.tuple) == pytest.approx(alpha / H ** dim, rel=1e-14)


def test_missing_dimension_is_an_error():
    with pytest.raises(ValueError):
        Kernel("wendland_c2", 1, H).tuple


# Lattice sum sum_j dx^2 W(|r_ij|) for an interior point of an infinite square lattice. The
# tolerance at h = 1.3 dx is the lattice (not the kernel) error: cubic is at 5e-5, Wendland C2
# over only 2.6 dx of support sits at +1.05 %, so it gets 1.5 % and a tighter check at h = 2 dx.
@pytest.mark.parametrize("name,h_over_dx,tol", [
    ("cubic_spline", 1.3, 1e-2),
    ("wendland_c2", 1.3, 1.5e-2),
    ("cubic_spline", 2.0, 2e-3),
    ("wendland_c2", 2.0, 2e-3),
])
def test_square_lattice_sum_is_one(name, h_over_dx, tol):
    dx = 0.1
    k = Kernel(name, 2, h_over_dx * dx)
    o = np.arange(-6, 7) * dx
    x, y = np.meshgrid(o, o, indexing="ij")
    total = dx * dx * k.w(np.hypot(x, y)).sum()
    assert abs(total - 1.0) < tol


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("dim", (2, 3))
def test_w_is_non_negative_and_vanishes_outside_support(name, dim):
    kern = Kernel(name, dim, H).tuple
    inside = np.linspace(0.0, 2.0 * H, 2001)[:-1]
    assert np.all(w(inside, kern) >= 0.0)
    assert np.all(w(inside[:-1], kern) > 0.0)  # strictly positive short of the edge
    outside = np.array([2.0 * H, 2.0 * H * (1 + 1e-12), 2.5 * H, 3.0 * H, 100.0 * H])
    assert np.all(w(outside, kern) == 0.0)
    assert np.all(f(outside, kern) == 0.0)


@pytest.mark.parametrize("name", NAMES)
def test_w_and_gradient_are_continuous_at_q1_and_q2(name):
    kern = Kernel(name, 2, H).tuple
    eps = 1e-9
    peak = kernel_w(0.0, kern)
    for q in (1.0, 2.0):
        lo, hi = (q - eps) * H, (q + eps) * H
        assert abs(kernel_w(lo, kern) - kernel_w(hi, kern)) < 1e-7 * peak
        # F * r = dW/dr must be continuous too (both kernels are at least C1)
        slope = peak / H
        assert abs(kernel_f(lo, kern) * lo - kernel_f(hi, kern) * hi) < 1e-7 * slope
    # W -> 0 continuously at the support edge
    assert kernel_w((2.0 - 1e-6) * H, kern) < 1e-12 * peak


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("dim", (2, 3))
def test_f_times_r_is_numerical_dw_dr(name, dim):
    kern = Kernel(name, dim, H).tuple
    r = np.linspace(0.01, 1.99, 199) * H
    step = 1e-6 * H
    fd = (w(r + step, kern) - w(r - step, kern)) / (2.0 * step)
    analytic = f(r, kern) * r
    slope_scale = np.abs(fd).max()
    np.testing.assert_allclose(analytic, fd, rtol=1e-5, atol=1e-7 * slope_scale)
    # W is monotone decreasing on (0, 2h), so grad_i W_ij = F r_ij points from i towards j
    assert np.all(f(r, kern) < 0.0)


@pytest.mark.parametrize("name", NAMES)
def test_f_at_zero_distance_is_zero(name):
    # the self pair must contribute no gradient (and no division by zero)
    assert kernel_f(0.0, Kernel(name, 2, H).tuple) == 0.0


@pytest.mark.parametrize("name", NAMES)
def test_kernel_scales_with_h(name):
    # W(r; h) = h^-dim w(r/h): doubling h at fixed q divides W by 2^dim
    for dim in (2, 3):
        a = Kernel(name, dim, H).tuple
        b = Kernel(name, dim, 2.0 * H).tuple
        for q in (0.0, 0.3, 1.0, 1.7):
            assert kernel_w(2.0 * q * H, b) == pytest.approx(kernel_w(q * H, a) / 2.0 ** dim,
                                                             rel=1e-13)


@pytest.mark.parametrize("name", NAMES)
def test_vectorised_helper_matches_compiled_kernel(name):
    k = Kernel(name, 2, H)
    r = np.linspace(0.0, 2.5 * H, 37).reshape(37, 1)
    got = k.w(r)
    assert got.shape == r.shape
    np.testing.assert_array_equal(got, w(r, k.tuple))


@pytest.mark.parametrize("name", NAMES)
def test_fused_kernel_matches_separate_f_and_w(name):
    # the branch-free (F, W) used to fill the pair table is the same function as F and W,
    # on both sides of the break at q = 1, at 0, at the support edge and beyond it
    from sphframe.kernels import kernel_fw

    for dim in (2, 3):
        kern = Kernel(name, dim, H).tuple
        for r in np.r_[np.linspace(0.0, 2.2 * H, 89), H, 2.0 * H, 1e-12 * H]:
            fr, wr = kernel_fw(float(r), kern)
            assert wr == pytest.approx(kernel_w(float(r), kern), rel=1e-13, abs=1e-15 / H ** dim)
            assert fr == pytest.approx(kernel_f(float(r), kern), rel=1e-13,
                                       abs=1e-15 / H ** (dim + 2))
