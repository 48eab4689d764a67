"""The two-level preconditioner's coarse space (sphframe.coarse): its groups, its matrix
P^T A P and envelope Cholesky against dense numpy, and what it does to conjugate gradients."""

from __future__ import annotations

import numpy as np

from sphframe.coarse import CoarseSpace, coarse_add, geometric_groups
from sphframe.linalg import BlockRows, NormalSolver


def lattice_gradient(nx, ny, h=1.0, cut_at=None):
    """B of a forward-difference gradient on an nx x ny lattice (row = node, 2 components;
    the last row and column difference backwards), as BlockRows and dense. ``cut_at``: no
    difference across the lattice column x = cut_at (two unconnected halves)."""
    n = nx * ny
    idx = np.arange(n).reshape(nx, ny)
    rows = []
    for i in range(nx):
        for j in range(ny):
            ent = {}
            for k, (di, dj) in enumerate(((1, 0), (0, 1))):
                a, b = (i, j), (i + di, j + dj)
                if b[0] >= nx or b[1] >= ny:
                    a, b = (i - di, j - dj), (i, j)
                if cut_at is not None and k == 0 and (a[0] < cut_at) != (b[0] < cut_at):
                    a = b = None
                if a is None:
                    continue
                for node, s in ((idx[a], -1.0 / h), (idx[b], 1.0 / h)):
                    ent.setdefault(node, np.zeros(2))[k] += s
            rows.append(ent)
    B = BlockRows(n, n, 2, capacity=1)
    B.reserve(sum(len(r) for r in rows))
    dense = np.zeros((2 * n, n))
    e = 0
    for r, ent in enumerate(rows):
        B.indptr[r] = e
        for c, v in sorted(ent.items()):
            B.indices[e], B.values[e] = c, v
            dense[2 * r:2 * r + 2, c] = v
            e += 1
    B.indptr[n] = e
    pos = np.stack(np.meshgrid(np.arange(nx) * h, np.arange(ny) * h, indexing="ij"),
                   axis=-1).reshape(n, 2)
    return B, dense, pos


def test_groups_are_cells_numbered_column_by_column():
    pos = np.array([[0.1, 0.1], [0.9, 0.2], [1.1, 0.1], [0.2, 1.5], [2.5, 0.3], [0.3, 0.4]])
    mask = np.array([1, 1, 1, 1, 1, 0], dtype=np.int8)
    work = CoarseSpace(len(pos))
    ng = geometric_groups(pos, mask, 1.0, work)
    # cells (ix, iy) from the lower-left point: (0,0) (0,0) (1,0) (0,1) (2,0); masked: none
    assert ng == 4
    assert work.groups.tolist() == [0, 0, 2, 1, 3, -1]


def test_coarse_correction_is_the_exact_coarse_solve():
    rng = np.random.default_rng(7)
    B, dense, pos = lattice_gradient(12, 8)
    n = B.nr
    w = rng.uniform(0.5, 2.0, n)
    mask = np.ones(n, dtype=np.int8)
    mask[7::8] = 0                       # the top row: a fixed (Dirichlet) pressure
    work = CoarseSpace(n)
    ng = geometric_groups(pos, mask, 3.0, work)
    work.build(B, w, mask, ng)
    assert np.all(work.alive[:ng] == 1)
    P = np.zeros((n, ng))
    keep = mask != 0
    P[np.flatnonzero(keep), work.groups[keep]] = 1.0
    A = dense.T @ (np.repeat(w, 2)[:, None] * dense)
    Ac = P.T @ A @ P
    r = rng.normal(size=n)
    z0 = rng.normal(size=n)
    z = z0.copy()
    coarse_add(r, work.groups, mask, ng, work.first, work.env_ptr, work.env, work.alive,
               work.y, z)
    assert np.allclose(z - z0, P @ np.linalg.solve(Ac, P.T @ r), rtol=1e-10, atol=1e-12)


def _solve(B, w, c, mask, coarse_cell, pos):
    x = np.zeros(B.nc)
    solver = NormalSolver(B.nr, B.nc, 2)
    coarse = None
    if coarse_cell:
        coarse = CoarseSpace(B.nc)
        coarse.build(B, w, mask, geometric_groups(pos, mask, coarse_cell, coarse))
    it, res = solver.solve(B, w, c.copy(), x, mask.copy(), 1e-10, 5000, coarse)
    return x, it, res, coarse


def _consistent_system(B, fixed, seed):
    """Unit row weights, a mask fixing the unknowns ``fixed`` at zero, and the right-hand side
    B^T W t of a random t: in the range of B^T W B, so consistent even where it is singular."""
    n = B.nr
    w = np.ones(n)
    mask = np.ones(n, dtype=np.int8)
    mask[fixed] = 0
    t = np.random.default_rng(seed).normal(size=(n, 2))
    c = np.zeros(n)
    NormalSolver(n, n, 2).rhs(B, w, t, mask, c)
    return w, mask, c


def test_two_level_cg_gives_the_same_solution_in_far_fewer_iterations():
    # a Poisson problem as the projection poses it: the normal equations of a gradient,
    # pressure fixed on the top row, 64 x 32 unknowns
    rng = np.random.default_rng(3)
    B, dense, pos = lattice_gradient(64, 32, h=0.01)
    n = B.nr
    w = np.ones(n)
    mask = np.ones(n, dtype=np.int8)
    mask[31::32] = 0
    c = rng.normal(size=n) * mask
    x1, it1, res1, _ = _solve(B, w, c, mask, 0.0, pos)
    x2, it2, res2, _ = _solve(B, w, c, mask, 0.04, pos)
    assert res1 <= 1e-10 and res2 <= 1e-10
    assert np.allclose(x2, x1, rtol=1e-7, atol=1e-9 * np.abs(x1).max())
    assert it2 <= 0.4 * it1, (it1, it2)


def test_a_group_that_no_fixed_pressure_holds_is_dropped():
    # two halves with no coupling; only the left one has a fixed row. The right half's
    # constant pressure is in the null space: its coarse pivots vanish and those groups
    # leave the coarse space, and a consistent system is still solved
    B, dense, pos = lattice_gradient(16, 8, cut_at=8)
    w, mask, c = _consistent_system(B, slice(7, 64, 8), seed=5)   # the left half's top row
    x, it, res, coarse = _solve(B, w, c, mask, 4.0, pos)
    right = coarse.groups[64:]
    assert np.any(coarse.alive[np.unique(right)] == 0)
    assert res <= 1e-10 and np.all(np.isfinite(x))


def test_a_detached_droplet_with_round_off_is_dropped_not_amplified():
    # A droplet that is exactly one coarse group: the gradient of a constant over it vanishes,
    # but only to round-off in SPH (corrected-gradient rows sum to ~1e-16, not 0). Its coarse
    # diagonal is then round-off, tiny and positive: it must leave the coarse space, or
    # (P^T A P)^-1 amplifies a null mode by ~1e20 and the conjugate gradients break down
    # (the dam break's plain projection stopped at step 405 that way).
    B, dense, pos = lattice_gradient(12, 4, cut_at=8)
    right = np.flatnonzero(pos[:, 0] >= 8.0)
    for r in right:                      # round-off in the droplet's rows
        for e in range(B.indptr[r], B.indptr[r + 1]):
            if B.values[e, 0] > 0:
                B.values[e, 0] *= 1.0 + 1e-13
    w, mask, c = _consistent_system(B, slice(3, 32, 4), seed=11)  # the left part's top row
    x, it, res, coarse = _solve(B, w, c, mask, 4.0, pos)
    g = np.unique(coarse.groups[right])
    assert len(g) == 1 and coarse.alive[g[0]] == 0
    assert res <= 1e-10 and np.all(np.isfinite(x))


def test_the_coarse_matrix_does_not_depend_on_the_thread_count():
    # the set-up's passes over B run over fixed row chunks, added in chunk order
    import numba
    import pytest
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 threads")
    rng = np.random.default_rng(11)
    B, _, pos = lattice_gradient(40, 30)
    w = rng.uniform(0.5, 2.0, B.nr)
    mask = np.ones(B.nr, dtype=np.int8)
    mask[29::30] = 0
    saved = numba.get_num_threads()
    built = []
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            work = CoarseSpace(B.nc)
            ng = geometric_groups(pos, mask, 4.0, work)
            work.build(B, w, mask, ng)
            built.append((ng, work.first[:ng].copy(), work.env_ptr[:ng + 1].copy(),
                          work.env[:work.env_ptr[ng]].copy(), work.alive[:ng].copy()))
    finally:
        numba.set_num_threads(saved)
    (ng1, f1, p1, e1, a1), (ng2, f2, p2, e2, a2) = built
    assert ng1 == ng2 and ng1 > 16     # more groups than chunks: every chunk has rows
    assert np.array_equal(f1, f2) and np.array_equal(p1, p2) and np.array_equal(a1, a2)
    assert np.array_equal(e1, e2)
