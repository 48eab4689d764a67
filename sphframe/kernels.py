"""Smoothing kernels, evaluated inside numba loops.

A kernel is chosen by name in the case file (``particles.kernel``). Inside compiled loops it is
passed as a tuple ``kern = (code, h, norm)`` — ``code`` an internal tag, never user-facing;
``h`` the smoothing length [m]; ``norm`` the dimension-dependent normalisation [1/m^dim].
Both kernels have compact support ``2h``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

_CUBIC = 0
_WENDLAND_C2 = 1

SUPPORT_OVER_H = 2.0  # both kernels vanish for r >= 2h


@njit(cache=True, inline="always")
def kernel_w(r, kern):
    """W(r, h) [1/m^dim] for distance ``r`` [m]."""
    code, h, norm = kern
    q = r / h
    if q >= 2.0:
        return 0.0
    if code == _CUBIC:  # paper Eq. 4
        if q < 1.0:
            return norm * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
        t = 2.0 - q
        return norm * 0.25 * t * t * t
    t = 1.0 - 0.5 * q  # Wendland C2 (support 2h)
    return norm * t * t * t * t * (2.0 * q + 1.0)


@njit(cache=True, inline="always")
def kernel_f(r, kern):
    """F(r) = (dW/dr)/r [1/m^(dim+2)], so that grad_i W_ij = F(r_ij) * (r_i - r_j).

    Written as (norm/h^2) (dW/dq)/q so the inner loops need no division for q < 1.
    """
    code, h, norm = kern
    q = r / h
    if q >= 2.0 or r <= 0.0:
        return 0.0
    c = norm / (h * h)
    if code == _CUBIC:
        if q < 1.0:
            return c * (-3.0 + 2.25 * q)
        t = 2.0 - q
        return c * (-0.75 * t * t / q)
    t = 1.0 - 0.5 * q
    return c * (-5.0 * t * t * t)


@njit(cache=True, inline="always")
def kernel_fw(r, kern):
    """``(F(r), W(r))`` together, as :func:`kernel_f` and :func:`kernel_w` give them.

    Written with max() and selects instead of branches on q, so the loop that fills the pair
    table (where q < 1 and q > 1 alternate unpredictably) does not stall on mispredictions.
    """
    code, h, norm = kern
    q = r / h
    c = norm / (h * h)
    if code == _CUBIC:
        t2 = max(2.0 - q, 0.0)
        t1 = max(1.0 - q, 0.0)
        w = norm * (0.25 * t2 * t2 * t2 - t1 * t1 * t1)  # = Eq. 4 piecewise
        f_in = c * (-3.0 + 2.25 * q)
        f_out = c * (-0.75 * t2 * t2 / max(q, 1.0))  # max(): no division by q < 1 (unused)
        f = f_in if q < 1.0 else f_out
    else:
        t = max(1.0 - 0.5 * q, 0.0)
        w = norm * t * t * t * t * (2.0 * q + 1.0)
        f = c * (-5.0 * t * t * t)
    return (f if r > 0.0 else 0.0), w


@njit(cache=True)
def _w_many(r, kern, out):
    for i in range(r.shape[0]):
        out[i] = kernel_w(r[i], kern)


_NORMS = {
    # name: (code, {dim: normalisation * h^dim})
    "cubic_spline": (_CUBIC, {1: 2.0 / 3.0, 2: 10.0 / (7.0 * math.pi), 3: 1.0 / math.pi}),
    "wendland_c2": (_WENDLAND_C2, {2: 7.0 / (4.0 * math.pi), 3: 21.0 / (16.0 * math.pi)}),
}

KERNEL_NAMES = tuple(_NORMS)


@dataclass(frozen=True)
class Kernel:
    """A smoothing kernel bound to a dimension and a smoothing length ``h`` [m]."""

    name: str
    dim: int
    h: float

    @property
    def support(self) -> float:
        """Radius beyond which W = 0 [m]."""
        return SUPPORT_OVER_H * self.h

    @property
    def tuple(self):
        """The ``(code, h, norm)`` tuple that compiled operators take."""
        code, norms = _NORMS[self.name]
        if self.dim not in norms:
            raise ValueError(f"kernel {self.name!r} has no {self.dim}-D normalisation")
        return (np.int64(code), float(self.h), float(norms[self.dim] / self.h ** self.dim))

    def w(self, r):
        """W(r) [1/m^dim] for distances ``r`` [m] (scalar or array; for set-up and analysis)."""
        return self.w_array(np.asarray(r, dtype=np.float64))

    def w_array(self, r: np.ndarray) -> np.ndarray:
        """W(r) for an array of distances [m], compiled (no Python loop over entries)."""
        r = np.asarray(r, dtype=np.float64)
        out = np.empty(r.size)
        _w_many(np.ascontiguousarray(r).ravel(), self.tuple, out)
        return out.reshape(r.shape)
