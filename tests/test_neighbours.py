"""Cell-linked-list neighbour search against brute force."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from helpers_lattice import build_table, mismatches, square_lattice, table_sets
from sphframe.neighbours import NeighbourList


def assert_exact(nl, pos, radius, rows=None):
    bad = mismatches(nl, pos, radius, rows)
    assert not bad, f"{len(bad)} rows differ from brute force, first (i, missing, extra): {bad[:3]}"


def test_random_points_in_box_2d():
    rng = np.random.default_rng(1)
    pos = rng.uniform(0.0, 1.0, (600, 2))
    nl = build_table(pos, 0.08, lo=(0.0, 0.0), hi=(1.0, 1.0))
    assert nl.count.sum() > 0
    assert_exact(nl, pos, 0.08)


def test_random_points_in_box_3d():
    rng = np.random.default_rng(2)
    pos = rng.uniform(-0.5, 0.5, (500, 3))
    nl = build_table(pos, 0.15, lo=(-0.5,) * 3, hi=(0.5,) * 3)
    assert nl.count.max() > 3
    assert_exact(nl, pos, 0.15)


def test_random_points_on_a_line_1d():
    # one dimension: the search is a single contiguous run of cells
    rng = np.random.default_rng(5)
    pos = rng.uniform(0.0, 1.0, (300, 1))
    nl = build_table(pos, 0.03, lo=(0.0,), hi=(1.0,))
    assert nl.count.max() > 3
    assert_exact(nl, pos, 0.03)


@pytest.mark.parametrize("radius_over_dx", (1.0, 2.0, 2.6))
def test_regular_lattice_with_points_on_cell_boundaries(radius_over_dx):
    # lo = 0 and spacing dx = radius / k put whole rows of points exactly on cell faces, and
    # many pairs exactly at distance = radius (which must be excluded: strict '<')
    dx = 0.05
    pos = square_lattice(20, dx, offset=0.0)
    radius = radius_over_dx * dx
    nl = build_table(pos, radius, lo=(0.0, 0.0), hi=(20 * dx, 20 * dx))
    assert_exact(nl, pos, radius)


def test_regular_lattice_counts_match_geometry():
    # an independent check of the brute force itself: interior lattice points with radius 2.6 dx
    # have exactly the lattice points with 0 < |k|^2 < 6.76: 20 of them
    dx = 0.1
    pos = square_lattice(15, dx)
    nl = build_table(pos, 2.6 * dx, lo=(0.0, 0.0), hi=(1.5, 1.5))
    inner = np.all((pos > 0.3) & (pos < 1.2), axis=1)
    assert inner.any()
    assert np.all(nl.count[inner] == 20)


def test_pair_just_inside_radius_across_two_cell_faces_is_found():
    # Cell size == search radius with no margin: x_i = 0.7999999999999999 (= 0.1 + 0.7, as a
    # cumulative lattice produces) lands in cell 7, x_j = 0.8999999999999999 rounds to
    # (x_j - lo) * inv_cell == 9.0, i.e. cell 9, two cells away, although
    # (x_j - x_i)^2 = 0.09999999999999998^2 < radius^2 = 0.01. The search only visits
    # adjacent cells, so the pair is dropped.
    radius = 0.1
    pos = np.array([[0.7999999999999999, 0.05], [0.8999999999999999, 0.05]])
    d = pos[1] - pos[0]
    assert d[0] * d[0] + d[1] * d[1] < radius * radius  # the pair is within the radius
    nl = build_table(pos, radius, lo=(0.0, 0.0), hi=(1.0, 1.0))
    assert nl.count.tolist() == [1, 1], (
        f"pair at distance {d[0]!r} < radius {radius} not found; cells {nl.cell_of.tolist()}")


def test_cumulative_lattice_is_exact():
    # the same failure in a natural setting: a lattice whose coordinates are built by repeated
    # addition of dx (np.cumsum) and searched with radius = dx
    dx = 0.1
    g = np.cumsum(np.full(10, dx))
    x, y = np.meshgrid(g, g, indexing="ij")
    pos = np.ascontiguousarray(np.stack([x.ravel(), y.ravel()], axis=1))
    nl = build_table(pos, dx, lo=(0.0, 0.0), hi=(1.0, 1.0))
    assert_exact(nl, pos, dx)


def test_clustered_points_many_per_cell():
    # 200 points in a region far smaller than a cell, plus a sparse background: the cell walk
    # must cope with very uneven occupancy (and the cluster overflows the initial width)
    rng = np.random.default_rng(3)
    cluster = 0.42 + 0.01 * rng.random((200, 2))
    background = rng.uniform(0.0, 1.0, (150, 2))
    pos = np.ascontiguousarray(np.vstack([background, cluster]))
    nl = build_table(pos, 0.1, lo=(0.0, 0.0), hi=(1.0, 1.0))
    assert nl.count.max() >= 199
    assert_exact(nl, pos, 0.1)


def test_table_grows_past_initial_width_and_stays_exact():
    rng = np.random.default_rng(4)
    sparse = rng.uniform(0.0, 1.0, (300, 2))
    nl = NeighbourList(2, 300, 0.05, (0.0, 0.0), (1.0, 1.0))
    assert nl.index.shape[1] == 48
    nl.build(sparse)
    assert nl.index.shape[1] == 48  # no growth needed
    assert_exact(nl, sparse, 0.05)

    dense = 0.5 + 0.02 * rng.random((300, 2))  # every point sees the other 299
    nl.build(dense)
    assert nl.index.shape[1] >= 299
    assert np.all(nl.count == 299)
    assert_exact(nl, dense, 0.05)

    nl.build(sparse)  # back to sparse: stale wide table must not leak old entries
    assert_exact(nl, sparse, 0.05)
    assert nl.builds == 3


def test_rebuild_after_motion_is_exact():
    rng = np.random.default_rng(5)
    pos = rng.uniform(0.0, 1.0, (400, 2))
    nl = build_table(pos, 0.07, lo=(0.0, 0.0), hi=(1.0, 1.0))
    pos2 = np.clip(pos + rng.normal(0.0, 0.05, pos.shape), 0.0, 1.0)
    nl.build(pos2)
    assert_exact(nl, pos2, 0.07)


def test_points_near_and_beyond_grid_edges():
    # grid [0, 1]^2; some points straddle the faces, some are far outside (binned into the edge
    # cells), and a few outside points are close to each other or to in-grid points
    rng = np.random.default_rng(6)
    radius = 0.1
    inside = rng.uniform(0.0, 1.0, (300, 2))
    faces = np.vstack([
        np.c_[rng.uniform(-0.05, 0.05, 40), rng.uniform(0, 1, 40)],
        np.c_[rng.uniform(0.95, 1.05, 40), rng.uniform(0, 1, 40)],
        np.c_[rng.uniform(0, 1, 40), rng.uniform(-0.05, 0.05, 40)],
        np.c_[rng.uniform(0, 1, 40), rng.uniform(0.95, 1.05, 40)],
        # the band past the last cell (ncell = ceil((hi - lo) / radius) + 1 reaches 1.1)
        np.c_[rng.uniform(1.05, 1.3, 40), rng.uniform(0, 1, 40)],
        np.c_[rng.uniform(0, 1, 40), rng.uniform(1.05, 1.3, 40)],
        np.c_[rng.uniform(1.05, 1.3, 20), rng.uniform(1.05, 1.3, 20)],
    ])
    far = np.array([
        [5.0, 0.5], [5.0, 0.55], [5.05, 0.5],      # a far-out cluster: mutual neighbours
        [-3.0, -3.0], [-3.02, -3.01],              # beyond a corner
        [1.0 + 0.5 * radius, 0.5],                 # just outside, next to in-grid points
        [0.5, 40.0], [0.5, -40.0], [1e6, 1e6],
    ])
    pos = np.ascontiguousarray(np.vstack([inside, faces, far]))
    nl = build_table(pos, radius, lo=(0.0, 0.0), hi=(1.0, 1.0))
    in_grid = np.flatnonzero(np.all((pos >= 0.0) & (pos <= 1.0), axis=1))
    assert_exact(nl, pos, radius, rows=in_grid)
    # clamping to edge cells never separates true neighbours, so outside rows are exact too
    assert_exact(nl, pos, radius)
    n0 = len(inside) + len(faces)
    assert set(nl.index[n0, : nl.count[n0]]) == {n0 + 1, n0 + 2}


def test_nan_position_gets_no_neighbours_and_does_not_disturb_others():
    rng = np.random.default_rng(7)
    pos = rng.uniform(0.0, 1.0, (200, 2))
    pos[17] = np.nan
    nl = build_table(pos, 0.1, lo=(0.0, 0.0), hi=(1.0, 1.0))
    assert nl.count[17] == 0
    assert_exact(nl, pos, 0.1)


def test_table_is_symmetric_and_has_no_self_or_duplicates():
    rng = np.random.default_rng(8)
    pos = rng.uniform(0.0, 1.0, (500, 2))
    nl = build_table(pos, 0.09, lo=(0.0, 0.0), hi=(1.0, 1.0))
    sets = table_sets(nl)
    for i in range(nl.n):
        row = nl.index[i, : nl.count[i]]
        assert len(set(row.tolist())) == len(row)
        assert i not in sets[i]
        for j in row:
            assert i in sets[j]


def test_fluid_order_is_a_permutation_in_cell_order():
    rng = np.random.default_rng(9)
    n, n_fluid = 400, 250
    pos = rng.uniform(0.0, 1.0, (n, 2))
    nl = build_table(pos, 0.1, lo=(0.0, 0.0), hi=(1.0, 1.0))
    out = np.full(n_fluid, -1, dtype=np.int64)
    nl.fluid_order(n_fluid, out)
    assert sorted(out.tolist()) == list(range(n_fluid))
    cells = nl.cell_of[out]
    assert np.all(np.diff(cells) >= 0)


def test_build_does_not_depend_on_thread_count():
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has a single thread on this machine")
    rng = np.random.default_rng(10)
    pos = rng.uniform(0.0, 1.0, (800, 2))
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        a = build_table(pos, 0.06, lo=(0.0, 0.0), hi=(1.0, 1.0))
        numba.set_num_threads(2)
        b = build_table(pos, 0.06, lo=(0.0, 0.0), hi=(1.0, 1.0))
    finally:
        numba.set_num_threads(old)
    np.testing.assert_array_equal(a.count, b.count)
    np.testing.assert_array_equal(a.index, b.index)


@pytest.mark.validation  # a long run
def test_verlet_reuse_gives_the_same_flow_as_rebuilding_every_step():
    # The scheduler reuses the neighbour table until particles may have crossed the skin; if its
    # criterion ever let a pair inside 2h go missing, the two runs would differ by far more than
    # round-off (a kernel value near 2h is ~1e-7 of W(0)). Both solves are converged to the
    # end: the pair table's order changes the sums' round-off, and the default's surface
    # correction, capped at 15 iterations a step, carries that on (2e-9 m apart after 300
    # steps; 3.4e-3 m before 21 December, when its start flipped between the last multipliers
    # and zero; converged, 2e-14 m).
    import math

    import sphframe

    converged = {"steps.pressure_projection.rtol": 1e-12,
                 "steps.pressure_projection.surface_correction_regularisation": 1e-9,
                 "steps.pressure_projection.surface_correction_rtol": 1e-13,
                 "steps.pressure_projection.surface_correction_max_iterations": 5000}
    runs = []
    for reuse in (True, False):
        sim = sphframe.prepare("dam_break", {"particles.dx_m": 0.04, "output.writers": [],
                                             "output.dir": "/tmp/unused", "time.end_s": 0.0,
                                             **converged})
        if not reuse:
            sim.nbrs.max_displacement = lambda pos: math.inf
        for _ in range(300):  # to t = 0.12 s: the column is collapsing fast
            sim.advance()
            sim._check()
        runs.append((sim.particles.id.copy(), sim.particles.position.copy(), sim.nbrs.builds))
    (id_a, pos_a, builds_a), (id_b, pos_b, builds_b) = runs
    assert builds_a < builds_b  # the table really was reused
    pa, pb = pos_a[np.argsort(id_a)], pos_b[np.argsort(id_b)]
    assert np.abs(pa - pb).max() < 1e-9


# ---------------------------------------------------------------- periodic axes
def _periodic_brute(pos, radius, period):
    """Neighbours by brute force with minimum-image distances along the periodic axes."""
    d = pos[:, None, :] - pos[None, :, :]
    per = np.asarray(period, float)
    wrap = per > 0
    d[..., wrap] -= per[wrap] * np.rint(d[..., wrap] / per[wrap])
    r2 = (d ** 2).sum(axis=-1)
    np.fill_diagonal(r2, np.inf)
    return [set(np.flatnonzero(row < radius ** 2)) for row in r2], d


@pytest.mark.parametrize("dim,period", [(2, (0.37, 0.0)), (3, (0.31, 0.0, 0.0)),
                                        (3, (0.0, 0.29, 0.0)), (3, (0.33, 0.3, 0.0))])
def test_periodic_search_matches_brute_force_across_the_seam(dim, period):
    from sphframe import Kernel
    from sphframe.neighbours import NeighbourList
    rng = np.random.default_rng(7)
    lo = np.zeros(dim)
    hi = np.where(np.asarray(period) > 0, period, 0.25)
    pos = rng.uniform(lo, hi, size=(500 if dim == 2 else 900, dim))
    kernel = Kernel("cubic_spline", dim, 0.035)
    radius = kernel.support + 0.01
    nl = NeighbourList(dim, len(pos), radius, lo, hi, kernel=kernel, period=period)
    nl.build(pos)
    want, d = _periodic_brute(pos, radius, period)
    got = [set(nl.index[i, : nl.count[i]].tolist()) for i in range(len(pos))]
    assert got == want
    across = sum(1 for i, s in enumerate(want) for j in s
                 if np.any(np.abs(pos[i] - pos[j])[np.asarray(period) > 0] > radius))
    assert across > 100                       # the seam is really crossed
    # the pair table: minimum-image separations and kernel values, inside the support only
    pairs = nl.pairs(pos)
    for i in range(0, len(pos), 7):
        js = pairs.index[i, : pairs.count[i]]
        inside = {j for j in want[i] if np.linalg.norm(d[i, j]) < kernel.support}
        assert set(js.tolist()) == inside
        np.testing.assert_allclose(pairs.rij[i, : pairs.count[i]], d[i, js], atol=1e-15)
        np.testing.assert_allclose(pairs.w[i, : pairs.count[i]],
                                   kernel.w(np.linalg.norm(d[i, js], axis=1)), rtol=1e-12,
                                   atol=1e-12 * float(kernel.w(0.0)))


def test_periodic_wrap_and_displacement():
    from sphframe.neighbours import NeighbourList
    nl = NeighbourList(2, 2, 0.05, (0.0, 0.0), (0.4, 0.2), period=(0.4, 0.0))
    pos = np.array([[0.399, 0.1], [0.2, 0.1]])
    nl.build(pos)
    pos[0, 0] += 0.002                         # across the seam
    assert nl.max_displacement(pos) == pytest.approx(0.002, abs=1e-12)
    nl.wrap(pos)
    assert pos[0, 0] == pytest.approx(0.001, abs=1e-12) and pos[1, 0] == 0.2
    assert nl.max_displacement(pos) == pytest.approx(0.002, abs=1e-12)


def test_a_period_shorter_than_three_radii_or_along_the_last_axis_is_refused():
    from sphframe.neighbours import NeighbourList
    with pytest.raises(ValueError, match="at least 3 search radii"):
        NeighbourList(2, 1, 0.1, (0.0, 0.0), (0.25, 1.0), period=(0.25, 0.0))
    with pytest.raises(ValueError, match="only leading axes"):
        NeighbourList(2, 1, 0.1, (0.0, 0.0), (1.0, 1.0), period=(0.0, 1.0))
