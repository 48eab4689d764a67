"""Plain helpers (no fixtures) shared by the numerics tests: lattices, brute-force neighbours,
and flattened pair lists for NumPy reference implementations of the operators."""

from __future__ import annotations

import numpy as np

from sphframe.kernels import kernel_f, kernel_w
from sphframe.neighbours import NeighbourList


def square_lattice(n: int, dx: float, dim: int = 2, offset: float = 0.5) -> np.ndarray:
    """``n**dim`` points at ``(i + offset) * dx`` per axis, shape (n**dim, dim)."""
    g = (np.arange(n) + offset) * dx
    axes = np.meshgrid(*([g] * dim), indexing="ij")
    return np.ascontiguousarray(np.stack([a.ravel() for a in axes], axis=1))


def interior(pos: np.ndarray, lo, hi, margin: float) -> np.ndarray:
    """Mask of points at least ``margin`` inside the box ``[lo, hi]``."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    return np.all((pos > lo + margin) & (pos < hi - margin), axis=1)


def build_table(pos: np.ndarray, radius: float, lo=None, hi=None, width: int = 48,
                kernel=None) -> NeighbourList:
    """A NeighbourList over the bounding box of ``pos`` (or ``lo``/``hi``), already built;
    with a ``kernel``, ``nl.pairs(pos)`` gives the operators' pair table."""
    lo = pos.min(axis=0) if lo is None else lo
    hi = pos.max(axis=0) if hi is None else hi
    nl = NeighbourList(pos.shape[1], len(pos), radius, lo, hi, width=width, kernel=kernel)
    nl.build(pos)
    return nl


def pair_d2(pos: np.ndarray) -> np.ndarray:
    """|r_i - r_j|^2 for all pairs, summed component by component in the same order as the
    compiled loops, so that ``d2 < radius**2`` is decided identically."""
    d = pos[:, None, :] - pos[None, :, :]
    d2 = np.zeros(d.shape[:2])
    for k in range(pos.shape[1]):
        d2 = d2 + d[..., k] * d[..., k]
    return d2


def brute_force_neighbours(pos: np.ndarray, radius: float) -> list[set[int]]:
    d2 = pair_d2(pos)
    np.fill_diagonal(d2, np.inf)
    with np.errstate(invalid="ignore"):
        close = d2 < radius * radius  # NaN compares False, as in the compiled search
    return [set(np.flatnonzero(row).tolist()) for row in close]


def table_sets(nl: NeighbourList) -> list[set[int]]:
    return [set(nl.index[i, : nl.count[i]].tolist()) for i in range(nl.n)]


def mismatches(nl: NeighbourList, pos: np.ndarray, radius: float, rows=None) -> list:
    """``(i, missing, extra)`` for every row whose table differs from brute force."""
    ref = brute_force_neighbours(pos, radius)
    got = table_sets(nl)
    rows = range(len(pos)) if rows is None else rows
    return [(i, sorted(ref[i] - got[i]), sorted(got[i] - ref[i])) for i in rows if ref[i] != got[i]]


def pairs(nl: NeighbourList):
    """Flattened ``(I, J)`` of every table entry (each unordered pair appears twice)."""
    counts = nl.count.astype(np.int64)
    i = np.repeat(np.arange(nl.n), counts)
    mask = np.arange(nl.index.shape[1])[None, :] < counts[:, None]
    j = nl.index[mask].astype(np.int64)
    return i, j


def pair_geometry(pos: np.ndarray, i: np.ndarray, j: np.ndarray, kern):
    """r_ij = r_i - r_j, |r_ij|, W_ij and F_ij for flattened pairs."""
    rij = pos[i] - pos[j]
    r = np.sqrt((rij * rij).sum(axis=1))
    w = np.array([kernel_w(float(x), kern) for x in r])
    f = np.array([kernel_f(float(x), kern) for x in r])
    return rij, r, w, f
