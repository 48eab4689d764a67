"""The compiled sparse solvers: block-row matrices, conjugate gradients on the weighted normal
equations and BiCGSTAB, checked against dense numpy."""

from __future__ import annotations

import numpy as np
import pytest

from sphframe.linalg import BlockRows, NormalSolver


def random_block_rows(rng, nr, nc, dim, per_row=5, empty_cols=()):
    """A random B with ``per_row`` entries per row block, none in ``empty_cols``; also dense."""
    B = BlockRows(nr, nc, dim, capacity=4)
    allowed = np.array([c for c in range(nc) if c not in set(empty_cols)])
    B.reserve(nr * per_row)
    dense = np.zeros((nr * dim, nc))
    e = 0
    for r in range(nr):
        B.indptr[r] = e
        for c in rng.choice(allowed, per_row, replace=True):  # repeated columns add up
            v = rng.normal(size=dim)
            B.indices[e], B.values[e] = c, v
            dense[r * dim:(r + 1) * dim, c] += v
            e += 1
    B.indptr[nr] = e
    return B, dense


def test_reserve_grows_and_keeps_room():
    B = BlockRows(3, 3, 2, capacity=2)
    B.reserve(100)
    assert B.capacity >= 100 and B.values.shape == (B.capacity, 2)


def _rhs(B, w, y, mask):
    """B^T W y through the solver's own scatter (the right-hand side of a test system)."""
    c = np.zeros(B.nc)
    NormalSolver(B.nr, B.nc, B.dim).rhs(B, w, y, mask, c)
    return c


def _weighted_system(seed, nr, nc, dim, per_row, frozen):
    """A random B (and its dense copy), weights in [0.5, 2], a right-hand side y of shape
    (nr, dim) and a column mask with ``frozen`` columns set to 0: (rng, B, dense, w, y, mask)."""
    rng = np.random.default_rng(seed)
    B, dense = random_block_rows(rng, nr, nc, dim, per_row=per_row)
    w = rng.uniform(0.5, 2.0, nr)
    y = rng.normal(size=(nr, dim))
    mask = np.ones(nc, dtype=np.int8)
    mask[frozen] = 0
    return rng, B, dense, w, y, mask


@pytest.mark.parametrize("dim", [2, 3, 4])
def test_normal_equations_solved_to_the_least_squares_solution(dim):
    # dim 3 and 4: a 2-D or 3-D gradient with the penalty stacked as one more component
    nr, nc, frozen = 60, 40, [3, 17]
    rng, B, dense, w, t, mask = _weighted_system(2, nr, nc, dim, 6, frozen)
    c = np.zeros(nc)
    solver = NormalSolver(nr, nc, dim)
    solver.rhs(B, w, t, mask, c)
    x = rng.normal(size=nc)  # a poor initial guess, with values on the frozen columns
    it, res = solver.solve(B, w, c, x, mask, 1e-12, 500)
    assert res <= 1e-12 and 0 < it < 500
    keep = np.flatnonzero(mask)
    sw = np.sqrt(np.repeat(w, dim))
    ref, *_ = np.linalg.lstsq(sw[:, None] * dense[:, keep], sw * t.ravel(), rcond=None)
    assert np.allclose(x[keep], ref, rtol=1e-8, atol=1e-10)
    assert np.all(x[frozen] == 0.0)


def test_column_without_entries_is_frozen_not_singular():
    # an isolated particle's pressure appears in no gradient: its column is empty, and the
    # solver fixes it at zero instead of dividing by a zero diagonal
    rng = np.random.default_rng(4)
    nr, nc, dim = 30, 20, 2
    B, dense = random_block_rows(rng, nr, nc, dim, empty_cols=(5,))
    w = np.ones(nr)
    t = rng.normal(size=(nr, dim))
    mask = np.ones(nc, dtype=np.int8)
    c = _rhs(B, w, t, mask)
    x = np.full(nc, 7.0)
    it, res = NormalSolver(nr, nc, dim).solve(B, w, c, x, mask, 1e-10, 500)
    assert res <= 1e-10 and np.all(np.isfinite(x))
    assert mask[5] == 0 and x[5] == 0.0


def test_zero_right_hand_side_returns_zero_at_once():
    rng = np.random.default_rng(5)
    B, _ = random_block_rows(rng, 10, 8, 2)
    x = np.ones(8)
    it, res = NormalSolver(10, 8, 2).solve(B, np.ones(10), np.zeros(8), x,
                                           np.ones(8, dtype=np.int8), 1e-8, 10)
    assert (it, res) == (0, 0.0) and np.all(x == 0.0)


def test_iteration_cap_reports_the_residual_reached():
    rng = np.random.default_rng(6)
    nr, nc, dim = 80, 60, 2
    B, _ = random_block_rows(rng, nr, nc, dim, per_row=8)
    w = np.ones(nr)
    mask = np.ones(nc, dtype=np.int8)
    c = _rhs(B, w, rng.normal(size=(nr, dim)), mask)
    it, res = NormalSolver(nr, nc, dim).solve(B, w, c, np.zeros(nc), mask, 1e-14, 3)
    assert it == 3 and 1e-14 < res < 1.0


@pytest.mark.parametrize("dim", [2, 3, 4])
def test_right_hand_side_matches_dense(dim):
    nr, nc = 50, 35
    _, B, dense, w, y, mask = _weighted_system(7, nr, nc, dim, 5, [2, 9])
    out = np.full(nc, np.nan)
    NormalSolver(nr, nc, dim).rhs(B, w, y, mask, out)
    ref = dense.T @ (np.repeat(w, dim) * y.ravel())
    assert np.allclose(out[mask == 1], ref[mask == 1], rtol=1e-12, atol=1e-12)
    assert np.all(out[mask == 0] == 0.0)


def test_solution_does_not_depend_on_the_thread_count():
    # the scatter sums are taken per fixed row chunk and added in chunk order
    numba = pytest.importorskip("numba")
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 threads")
    rng = np.random.default_rng(8)
    nr, nc, dim = 400, 300, 3
    B, _ = random_block_rows(rng, nr, nc, dim, per_row=8)
    w = rng.uniform(0.5, 2.0, nr)
    mask = np.ones(nc, dtype=np.int8)
    c = _rhs(B, w, rng.normal(size=(nr, dim)), mask)
    saved = numba.get_num_threads()
    results = []
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            x = np.zeros(nc)
            it, res = NormalSolver(nr, nc, dim).solve(B, w, c.copy(), x, mask.copy(), 1e-10,
                                                      50)
            results.append((it, res, x))
    finally:
        numba.set_num_threads(saved)
    (it1, res1, x1), (it2, res2, x2) = results
    assert it1 == it2 and res1 == res2 and np.array_equal(x1, x2)


def test_bicgstab_solves_a_nonsymmetric_system_with_frozen_unknowns():
    from sphframe.linalg import BiCGStabSolver

    rng = np.random.default_rng(9)
    n = 120
    A = BlockRows(n, n, 1, n * 8)
    dense = np.zeros((n, n))
    e = 0
    for r in range(n):  # diagonally dominant, non-symmetric: a convection-diffusion stencil
        A.indptr[r] = e
        for c, v in ((r, 4.0), ((r + 1) % n, -1.5), ((r - 1) % n, -0.5),
                     ((r + 7) % n, rng.uniform(-1, 1))):
            A.indices[e], A.values[e, 0] = c, v
            dense[r, c] += v
            e += 1
    A.indptr[n] = e
    mask = np.ones(n, dtype=np.int8)
    frozen = [4, 50]
    mask[frozen] = 0
    b = rng.normal(size=n)
    x = rng.normal(size=n)
    it, res = BiCGStabSolver(n).solve(A, b.copy(), x, mask, 1e-12, 200)
    keep = np.flatnonzero(mask)
    ref = np.linalg.solve(dense[np.ix_(keep, keep)], b[keep])
    assert res <= 1e-12 and 0 < it < 200
    assert np.allclose(x[keep], ref, rtol=1e-9, atol=1e-11)
    assert np.all(x[frozen] == 0.0)


def test_cg_solver_matches_a_direct_solve_and_freezes_masked_unknowns():
    from sphframe.linalg import BlockRows, CGSolver
    rng = np.random.default_rng(3)
    n = 60
    dense = rng.normal(0.0, 1.0, (n, n)) * (rng.uniform(size=(n, n)) < 0.1)
    dense = dense @ dense.T + n * np.eye(n)          # symmetric positive definite
    A = BlockRows(n, n, 1, n * n)
    rows, cols = np.nonzero(dense)
    A.indptr[1:] = np.cumsum(np.bincount(rows, minlength=n))
    A.indices[: len(rows)] = cols
    A.values[: len(rows), 0] = dense[rows, cols]
    b = rng.normal(0.0, 1.0, n)
    x = np.zeros(n)
    mask = np.ones(n, dtype=np.int8)
    it, res = CGSolver(n).solve(A, b.copy(), x, mask, 1e-12, 500)
    assert res <= 1e-12 and 0 < it < n
    np.testing.assert_allclose(x, np.linalg.solve(dense, b), rtol=0, atol=1e-10)
    mask[:5] = 0                                       # fixed at zero: their rows drop out
    keep = np.arange(5, n)
    x = np.ones(n)
    CGSolver(n).solve(A, b.copy(), x, mask, 1e-12, 500)
    assert np.all(x[:5] == 0.0)
    np.testing.assert_allclose(x[keep], np.linalg.solve(dense[np.ix_(keep, keep)], b[keep]),
                               rtol=0, atol=1e-10)


def _square(rng, n, symmetric):
    """A diagonally dominant square scalar BlockRows (symmetric positive definite if asked)."""
    dense = rng.normal(0.0, 1.0, (n, n)) * (rng.uniform(size=(n, n)) < 0.08)
    dense = dense @ dense.T if symmetric else dense
    dense += n * 0.5 * np.eye(n)
    A = BlockRows(n, n, 1, n * n)
    rows, cols = np.nonzero(dense)
    A.indptr[1:] = np.cumsum(np.bincount(rows, minlength=n))
    A.indices[: len(rows)] = cols
    A.values[: len(rows), 0] = dense[rows, cols]
    return A


def _solve_square(kind, seed):
    from sphframe.linalg import BiCGStabSolver, CGSolver
    rng = np.random.default_rng(seed)
    n = 700                                   # several items per chunk on every thread
    A = _square(rng, n, symmetric=kind == "cg")
    mask = np.ones(n, dtype=np.int8)
    mask[::97] = 0
    x = np.zeros(n)
    solver = CGSolver(n) if kind == "cg" else BiCGStabSolver(n)
    it, res = solver.solve(A, rng.normal(size=n), x, mask, 1e-11, 400)
    return it, res, x


def _solve_two_level(_kind, seed):
    from sphframe.coarse import CoarseSpace, geometric_groups
    rng = np.random.default_rng(seed)
    nr, nc, dim = 900, 600, 3
    B, _ = random_block_rows(rng, nr, nc, dim, per_row=8)
    w = rng.uniform(0.5, 2.0, nr)
    mask = np.ones(nc, dtype=np.int8)
    mask[::53] = 0
    pos = rng.uniform(0.0, 10.0, (nc, 2))
    coarse = CoarseSpace(nc)
    coarse.build(B, w, mask, geometric_groups(pos, mask, 2.5, coarse))
    c = _rhs(B, w, rng.normal(size=(nr, dim)), mask)
    x = np.zeros(nc)
    it, res = NormalSolver(nr, nc, dim).solve(B, w, c, x, mask.copy(), 1e-10, 300, coarse)
    return it, res, x


@pytest.mark.parametrize("kind,solve", [("cg", _solve_square), ("bicgstab", _solve_square),
                                        ("two-level normal CG", _solve_two_level)])
def test_every_solver_gives_the_same_bits_on_any_thread_count(kind, solve):
    numba = pytest.importorskip("numba")
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 threads")
    saved = numba.get_num_threads()
    results = []
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            results.append(solve(kind, 11))
    finally:
        numba.set_num_threads(saved)
    (it1, res1, x1), (it2, res2, x2) = results
    assert it1 > 1 and res1 < 1e-6, "the solve did not run"
    assert it1 == it2 and res1 == res2 and np.array_equal(x1, x2)
