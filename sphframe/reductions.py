"""Reductions that do not depend on the thread count, shared by every solver.

A ``parallel=True`` sum is a tree whose shape follows the number of threads, so its last bits
change with it. The solvers instead split every vector into :data:`CHUNKS` fixed slices (slice
``m`` of ``n`` items is ``m n // CHUNKS .. (m + 1) n // CHUNKS``), sum each slice in order into
a row of a ``(CHUNKS, k)`` work array, and add the rows in order (:func:`ordered_sum`,
:func:`chunk_sum`): the same bits on 1 thread or 16. Used by :mod:`sphframe.linalg`,
:mod:`sphframe.coarse` and the plugins' own solvers.
"""

from __future__ import annotations

from numba import njit

#: fixed slices of every chunked loop and reduction (a constant: results would change with it)
CHUNKS = 16


@njit(cache=True)
def ordered_sum(part):
    """The sum of a 1-D array of chunk partial sums, in chunk order."""
    s = 0.0
    for m in range(part.shape[0]):
        s += part[m]
    return s


@njit(cache=True)
def chunk_sum(part, c):
    """The sum of column ``c`` of a ``(CHUNKS, k)`` array of partial sums, in chunk order."""
    s = 0.0
    for m in range(part.shape[0]):
        s += part[m, c]
    return s


@njit(cache=True)
def longest_row(indptr):
    """The most entries in one row of a compressed-row matrix (``indptr``: row starts)."""
    n = 0
    for r in range(indptr.shape[0] - 1):
        n = max(n, indptr[r + 1] - indptr[r])
    return n
