"""Neighbour search: a cell-linked list (cell size = search radius) built in numba.

Particles are binned by a counting sort; each particle's neighbours (``j != i`` within the search
radius) are stored in a fixed-width table ``index[i, :count[i]]``. The search radius is the kernel
support plus a skin, so pairs stay valid while particles move within one step. The fluid block can
be reordered by cell (:meth:`NeighbourList.fluid_order`) so neighbour loops walk memory in order.
"""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from .kernels import kernel_fw
from .operators import FASTMATH


class Pairs(NamedTuple):
    """The pair table at one set of positions (:meth:`NeighbourList.pairs`), by name: read its
    fields by name (``pairs.rij``), in Python and in compiled code alike, so that a field
    added later breaks no plugin. In a compiled pair loop, bind the fields the kernel reads
    to locals once, before the loop (``count, index, fk = pairs.count, pairs.index,
    pairs.f``): read inside the loop, ``continuity_rate`` took 18 % longer (CPU time, same
    results to the bit).

    ``count`` (n,) int32 and ``index`` (n, width) int32: ``index[i, :count[i]]`` are the
    neighbours ``j != i`` strictly inside the kernel support; ``rij`` (n, width, dim) = r_i - r_j
    [m] of each; ``f`` (n, width) = F(r_ij) = (dW/dr)/r [1/m^(dim+2)], so that
    grad_i W_ij = f rij; ``w`` (n, width) = W(r_ij) [1/m^dim]; ``w0`` = W(0) [1/m^dim].
    """

    count: np.ndarray
    index: np.ndarray
    rij: np.ndarray
    f: np.ndarray
    w: np.ndarray
    w0: float


@njit(cache=True, inline="always")
def _cell_coord(x, lo, inv_cell, n):
    f = (x - lo) * inv_cell
    if not f >= 0.0:  # also NaN
        return 0
    if f >= n:
        return n - 1
    return int(f)


@njit(cache=True)
def _bin(pos, lo, inv_cell, ncell, cell_of, cell_start, order, cursor, spos):
    n, dim = pos.shape
    cell_start[:] = 0
    for i in range(n):
        c = 0
        for k in range(dim):
            c = c * ncell[k] + _cell_coord(pos[i, k], lo[k], inv_cell[k], ncell[k])
        cell_of[i] = c
        cell_start[c + 1] += 1
    for c in range(cell_start.shape[0] - 1):
        cell_start[c + 1] += cell_start[c]
    for c in range(cell_start.shape[0] - 1):
        cursor[c] = cell_start[c]
    for i in range(n):
        c = cell_of[i]
        order[cursor[c]] = i
        for k in range(dim):  # positions in cell order: the search reads them contiguously
            spos[cursor[c], k] = pos[i, k]
        cursor[c] += 1


@njit(cache=True, parallel=True)
def _search(pos, spos, lo, inv_cell, ncell, period, offsets, cell_start, order, r2, index,
            count, worst):
    """Fill ``index``/``count``; return the largest neighbour count found (may exceed width).

    ``offsets`` are the neighbour-cell offsets of the leading dim - 1 axes; along the last
    axis the three cells c-1, c, c+1 are consecutive in the cell order, so each offset is one
    contiguous run of ``spos``. A leading axis with ``period[k] > 0`` wraps: its cells are
    neighbours across the seam, and distances along it are minimum images.
    """
    n, dim = pos.shape
    width = index.shape[1]
    last = dim - 1
    nl = ncell[last]
    for i in prange(n):
        cnt = 0
        x0 = pos[i, 0]
        x1 = pos[i, 1] if dim > 1 else 0.0
        x2 = pos[i, 2] if dim > 2 else 0.0
        # the home cell's coordinates as scalars (no per-particle array allocation), dim <= 3
        h0 = _cell_coord(x0, lo[0], inv_cell[0], ncell[0])
        h1 = _cell_coord(x1, lo[1], inv_cell[1], ncell[1]) if dim > 1 else 0
        h2 = _cell_coord(x2, lo[2], inv_cell[2], ncell[2]) if dim > 2 else 0
        p0 = period[0]
        p1 = period[1] if dim > 2 else 0.0   # only leading axes are periodic
        hl = h0 if last == 0 else (h1 if last == 1 else h2)
        l0 = max(hl - 1, 0)
        l1 = min(hl + 1, nl - 1)
        for o in range(offsets.shape[0]):
            c = 0
            inside = True
            for k in range(last):
                ck = (h0 if k == 0 else h1) + offsets[o, k]
                if period[k] > 0.0:
                    ck = ck % ncell[k]
                elif ck < 0 or ck >= ncell[k]:
                    inside = False
                    break
                c = c * ncell[k] + ck
            if not inside:
                continue
            c *= nl
            for s in range(cell_start[c + l0], cell_start[c + l1 + 1]):
                d0 = x0 - spos[s, 0]
                if p0 > 0.0:
                    d0 -= p0 * np.rint(d0 / p0)
                d1 = x1 - spos[s, 1] if dim > 1 else 0.0
                if p1 > 0.0:
                    d1 -= p1 * np.rint(d1 / p1)
                d2 = x2 - spos[s, 2] if dim > 2 else 0.0
                if d0 * d0 + d1 * d1 + d2 * d2 < r2:
                    j = order[s]
                    if j == i:
                        continue
                    if cnt < width:
                        index[i, cnt] = j
                    cnt += 1
        count[i] = min(cnt, width)
        worst[i] = cnt
    return worst.max() if n > 0 else 0


@njit(cache=True, parallel=True)
def _max_displacement(pos, ref, period):
    dmax = 0.0
    for i in prange(pos.shape[0]):
        d2 = 0.0
        for k in range(pos.shape[1]):
            d = pos[i, k] - ref[i, k]
            if period[k] > 0.0:   # a particle wrapped across the seam moved by d - L
                d -= period[k] * np.rint(d / period[k])
            d2 += d * d
        dmax = max(dmax, d2)
    return math.sqrt(dmax)


@njit(cache=True, parallel=True)
def _wrap(pos, lo, period):
    for i in prange(pos.shape[0]):
        for k in range(pos.shape[1]):
            if period[k] > 0.0:
                pos[i, k] = lo[k] + (pos[i, k] - lo[k]) % period[k]


@njit(cache=True)
def _fluid_order(order, n_fluid, out):
    m = 0
    for s in range(order.shape[0]):
        i = order[s]
        if i < n_fluid:
            out[m] = i
            m += 1


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _pair_geometry(pos, count, index, kern, r2max, period, pcount, pindex, rij, fk, wk):
    """Compact the Verlet table to the pairs inside the kernel support and store, per pair,
    r_ij = r_i - r_j, F(r_ij) and W(r_ij) (so later passes evaluate no kernel)."""
    dim = pos.shape[1]
    p0 = period[0]
    p1 = period[1] if dim > 2 else 0.0
    for i in prange(pos.shape[0]):
        m = 0
        x0 = pos[i, 0]
        x1 = pos[i, 1] if dim > 1 else 0.0
        x2 = pos[i, 2] if dim > 2 else 0.0
        for n in range(count[i]):
            j = index[i, n]
            d0 = x0 - pos[j, 0]
            if p0 > 0.0:   # the minimum image across a periodic seam
                d0 -= p0 * np.rint(d0 / p0)
            d1 = x1 - pos[j, 1] if dim > 1 else 0.0
            if p1 > 0.0:
                d1 -= p1 * np.rint(d1 / p1)
            d2 = x2 - pos[j, 2] if dim > 2 else 0.0
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            f, w = kernel_fw(math.sqrt(r2), kern)
            # write every candidate into slot m and keep it only if inside the support: no
            # unpredictable branch (m <= n, so the slot exists)
            pindex[i, m] = j
            rij[i, m, 0] = d0
            if dim > 1:
                rij[i, m, 1] = d1
            if dim > 2:
                rij[i, m, 2] = d2
            fk[i, m] = f
            wk[i, m] = w
            m += 1 if r2 < r2max else 0
        pcount[i] = m


class NeighbourList:
    """Cell-linked-list neighbour table for ``n`` particles in ``dim`` dimensions.

    ``lo``/``hi`` [m] bound the grid (particles outside are binned into the edge cells, so a
    runaway particle costs time but never memory); ``radius`` [m] is the search radius (the
    kernel support plus a skin, so the table stays valid for several steps).
    After :meth:`build`, ``index[i, :count[i]]`` are the neighbours of ``i``.

    With a ``kernel`` (a :class:`sphframe.kernels.Kernel`), :meth:`pairs` gives the pair table
    the compiled operators take: the pairs inside the support at the current positions, with
    their separation vectors and kernel values, computed once per set of positions.
    """

    def __init__(self, dim: int, n: int, radius: float, lo, hi, width: int = 48, kernel=None,
                 period=None):
        self.dim, self.n, self.radius = dim, n, float(radius)
        self.kernel = kernel
        if kernel is not None and kernel.support > self.radius * (1.0 + 1e-12):
            raise ValueError(f"search radius {radius} m is smaller than the kernel support "
                             f"{kernel.support} m")
        self._pairs = None
        self._fresh = False
        self._epoch = 0          # counts position changes; derived quantities compare with it
        self._derived = {}
        self.lo = np.asarray(lo, dtype=np.float64)
        hi = np.asarray(hi, dtype=np.float64)
        self.period = np.zeros(dim) if period is None else np.asarray(period, dtype=np.float64)
        if self.period[-1] > 0 or np.any(self.period < 0):
            raise ValueError("only leading axes (x, and y in 3-D) can be periodic")
        # cells a hair larger than the radius: rounding in floor() can never put two points
        # closer than the radius two cells apart
        self.inv_cell = np.full(dim, (1.0 - 1e-9) / self.radius)
        self.ncell = np.maximum(1, np.ceil((hi - self.lo) * self.inv_cell).astype(np.int64) + 1)
        for k in np.flatnonzero(self.period):
            # a whole number of cells, each at least the radius, tiles the period [lo, lo + L)
            cells = int(math.floor(self.period[k] * (1.0 - 1e-9) / self.radius))
            if cells < 3:
                raise ValueError(f"a period of {self.period[k]} m along axis {k} must be at "
                                 f"least 3 search radii ({3 * self.radius:.6g} m)")
            self.ncell[k] = cells
            self.inv_cell[k] = cells / self.period[k]
        ncells = int(np.prod(self.ncell))
        # offsets of the leading axes only; the search scans the last axis as one run
        lead = list(itertools.product((-1, 0, 1), repeat=dim - 1))
        self.offsets = np.array(lead, dtype=np.int64).reshape(len(lead), dim - 1)
        self.cell_of = np.empty(n, dtype=np.int64)
        self.cell_start = np.empty(ncells + 1, dtype=np.int64)
        self.cursor = np.empty(ncells, dtype=np.int64)
        self.order = np.empty(n, dtype=np.int64)
        self.spos = np.empty((n, dim))
        self._worst = np.zeros(n, dtype=np.int64)
        self.count = np.zeros(n, dtype=np.int32)
        self.index = np.zeros((n, width), dtype=np.int32)
        self.builds = 0
        self.at_build = np.zeros((n, dim))

    def max_displacement(self, pos: np.ndarray) -> float:
        """Largest distance any particle moved since the last :meth:`build` [m]."""
        return _max_displacement(pos, self.at_build, self.period) if self.builds else math.inf

    def build(self, pos: np.ndarray) -> None:
        """Rebuild the table for positions ``pos`` (n, dim) [m]."""
        _bin(pos, self.lo, self.inv_cell, self.ncell, self.cell_of, self.cell_start,
             self.order, self.cursor, self.spos)
        worst = _search(pos, self.spos, self.lo, self.inv_cell, self.ncell, self.period,
                        self.offsets, self.cell_start, self.order, self.radius ** 2, self.index,
                        self.count, self._worst)
        if worst > self.index.shape[1]:  # rare: grow once, with head room, and redo
            self.index = np.zeros((self.n, int(worst * 1.25) + 4), dtype=np.int32)
            _search(pos, self.spos, self.lo, self.inv_cell, self.ncell, self.period,
                    self.offsets, self.cell_start, self.order, self.radius ** 2, self.index,
                    self.count, self._worst)
        self.at_build[:] = pos
        self.builds += 1
        self._fresh = False
        self._epoch += 1

    def moved(self) -> None:
        """Say that positions changed: the next :meth:`pairs` recomputes the pair geometry.

        The scheduler calls this at the start of every step and after every step operator
        whose ``writes`` include ``position``.
        """
        self._fresh = False
        self._epoch += 1

    def fields_changed(self) -> None:
        """Say that particle fields that derived quantities read (the density) changed at the
        same positions: the pair table stays, :meth:`derived` quantities are recomputed."""
        self._epoch += 1

    def derived(self, key, make, fill):
        """A quantity computed once per set of positions, like the pair table, and shared by
        every step that asks for it under the same ``key`` (e.g. the gradient-correction
        matrices or the free-surface marks).

        ``make()`` allocates the array on first use (once per run); ``fill(out)`` computes it in
        place at the current positions, and runs again only after :meth:`build`,
        :meth:`moved` or :meth:`fields_changed`. The key must name everything the result depends on besides the
        positions (its parameters). Returns the array.
        """
        entry = self._derived.get(key)
        if entry is None:
            entry = self._derived[key] = [make(), -1]
        if entry[1] != self._epoch:
            fill(entry[0])
            entry[1] = self._epoch
        return entry[0]

    def pairs(self, pos: np.ndarray) -> Pairs:
        """The pair table at positions ``pos`` (n, dim) [m], a :class:`Pairs` for the compiled
        operators of :mod:`sphframe.operators`.

        ``pairs.index[i, :pairs.count[i]]`` (int32) are the neighbours ``j != i`` strictly
        inside the kernel support 2h, ``pairs.rij[i, k]`` = r_i - r_j [m] of the k-th of them,
        ``pairs.f[i, k]`` = F(r_ij) = (dW/dr)/r [1/m^(dim+2)], so that grad_i W_ij = f * rij,
        ``pairs.w[i, k]`` = W(r_ij) [1/m^dim], and ``pairs.w0`` = W(0). Computed on the first call after :meth:`build` or
        :meth:`moved`, then reused: within one step all operators at the same positions share it.
        """
        if self.kernel is None:
            raise ValueError("this NeighbourList was made without a kernel: pass kernel=")
        width = self.index.shape[1]
        if self._pairs is None or self._pairs.index.shape[1] != width:
            n, dim = self.n, self.dim
            self._pairs = Pairs(np.zeros(n, dtype=np.int32), np.zeros((n, width), dtype=np.int32),
                                np.zeros((n, width, dim)), np.zeros((n, width)),
                                np.zeros((n, width)), float(self.kernel.w(0.0)))
            self._fresh = False
        if not self._fresh:
            t = self._pairs
            _pair_geometry(pos, self.count, self.index, self.kernel.tuple,
                           self.kernel.support ** 2, self.period, t.count, t.index, t.rij, t.f,
                           t.w)
            self._fresh = True
        return self._pairs

    def wrap(self, pos: np.ndarray) -> None:
        """Put positions that crossed a periodic seam back into [lo, lo + period) (in place)."""
        if np.any(self.period):
            _wrap(pos, self.lo, self.period)

    def fluid_order(self, n_fluid: int, out: np.ndarray) -> None:
        """Write into ``out`` the fluid indices in cell order (valid after :meth:`build`)."""
        _fluid_order(self.order, n_fluid, out)
