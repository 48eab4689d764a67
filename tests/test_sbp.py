"""The summation-by-parts correction of the projection's gradient (sphframe_isph.sbp, part
of the default scheme): what it guarantees, checked on the gradient of real runs against the
conditions written out here in numpy, independently of the compiled code.

* rows keep the gradient's linear exactness: a row with no free-surface neighbour changes by
  nothing on any linear function, a row touching the surface by nothing on a linear function
  that vanishes at the centroid of the surface particles it touches (so rest stays exact);
* the changed columns' sums sum_i m_i B'_ik vanish (along the wall next to a wall) and their
  first moments are trace-free (so the projection's divergence is exact for uniform and
  divergence-free linear velocities);
* nothing outside the changed rows and columns moves.
"""

from __future__ import annotations

import numpy as np
import pytest

import sphframe
from sphframe import CaseError
from sphframe_isph import sbp

FREE_FALL = {"fluid__blocks": [{"lo_m": [0.3, 0.5], "hi_m": [0.7, 0.9]}],
             "boundaries__tank__size_m": [1.0, 1.2], "fluid__initial_pressure": "zero"}
#: the correction's column system solved to the end, all but unregularised: what the
#: construction itself achieves
EXACT = {"steps__pressure_projection__surface_correction_regularisation": 1e-9,
         "steps__pressure_projection__surface_correction_max_iterations": 2000}


@pytest.fixture(scope="module")
def corrections(tmp_path_factory):
    """case -> the last correction of a short run: B before and after, and its context."""
    out = {}
    orig = sbp.SurfaceCorrection.__call__

    def spy(self, B, pairs, mass, rho, pos, mask, *args):
        nnz = int(B.indptr[-1])
        before = B.values[:nnz].copy()
        res = orig(self, B, pairs, mass, rho, pos, mask, *args)
        spy.last = dict(before=before, after=B.values[:nnz].copy(), indptr=B.indptr.copy(),
                        indices=B.indices[:nnz].copy(), mask=mask.copy(), pos=pos.copy(),
                        mass=mass.copy(), count=pairs[0].copy(), index=pairs[1].copy(),
                        has_wall=self.has_wall.copy(), tangent=self.tangent.copy(),
                        kidx=self.kidx.copy(), result=res)
        return res

    sbp.SurfaceCorrection.__call__ = spy
    try:
        for name, case, over in (("free_fall", "still_tank", {**FREE_FALL, "tf": 0.05}),
                                 ("dam_break", "dam_break", {"tf": 0.2, "dx": 0.04})):
            for setting, extra in (("default", {}), ("exact", EXACT)):
                sphframe.run(case, out=str(tmp_path_factory.mktemp(name)), output__writers=[],
                             output__progress=False, **over, **extra)
                out[name, setting] = spy.last
    finally:
        sbp.SurfaceCorrection.__call__ = orig
    return out


def _rows(c):
    return np.repeat(np.arange(c["indptr"].shape[0] - 1), np.diff(c["indptr"]))


@pytest.mark.parametrize("name", ["free_fall", "dam_break"])
def test_rows_keep_their_linear_exactness(corrections, name):
    c = corrections[name, "default"]
    nf, pos, mask = len(c["mask"]), c["pos"], c["mask"].astype(bool)
    rows, cols = _rows(c), c["indices"]
    delta = c["after"][:, :2] - c["before"][:, :2]
    changed = np.flatnonzero(np.abs(delta).sum(1) > 0)
    assert len(changed) > 0
    scale = np.abs(c["before"][:, :2]).max()
    worst = 0.0
    for i in np.unique(rows[changed]):
        e = np.flatnonzero(rows == i)
        nb = c["index"][i, :c["count"][i]]
        surf = [j for j in nb if j < nf and not mask[j]] + ([i] if not mask[i] else [])
        centre = pos[surf].mean(0) if surf else pos[i]
        d = pos[cols[e]] - centre                  # linear functions about the centre
        for f in (d[:, 0], d[:, 1]) + (() if surf else (np.ones(len(e)),)):
            worst = max(worst, np.abs(f @ delta[e]).max() / (scale * 0.04))
    assert worst < 1e-9


@pytest.mark.parametrize("name", ["free_fall", "dam_break"])
def test_only_band_rows_and_columns_change(corrections, name):
    c = corrections[name, "default"]
    inK = c["kidx"][c["indices"]] >= 0
    assert np.array_equal(c["after"][~inK], c["before"][~inK])
    assert np.array_equal(c["after"][:, 2], c["before"][:, 2])   # the penalty rows


def _column_conditions(c, values):
    """(interior columns' sums and trace-free moments, wall columns' tangential sums) over
    the changed columns."""
    rows, cols, m, pos = _rows(c), c["indices"], c["mass"], c["pos"]
    nf = len(c["mask"])
    keep = c["mask"][cols] != 0
    w = m[rows][keep, None] * values[keep, :2]
    k = cols[keep]
    d = pos[rows[keep]] - pos[k]
    cs = np.zeros((nf, 2))
    np.add.at(cs, k, w)
    tm = np.zeros((nf, 3))
    np.add.at(tm, k, np.stack([d[:, 0] * w[:, 1], d[:, 1] * w[:, 0],
                               d[:, 0] * w[:, 0] - d[:, 1] * w[:, 1]], 1))
    K = np.flatnonzero(c["kidx"][:nf] >= 0)
    wall = c["has_wall"][K] != 0
    inner = np.hstack([cs[K[~wall]], tm[K[~wall]]])
    along = (cs[K[wall]] * c["tangent"][K[wall]]).sum(1)
    return inner, along


@pytest.mark.parametrize("name", ["free_fall", "dam_break"])
def test_columns_are_summation_by_parts_when_solved_to_the_end(corrections, name):
    # the column conditions can be met everywhere, walls and corners included: solved to the
    # end, the defect is removed to the solver's tolerance (1e-6 of the defect, relative)
    c = corrections[name, "exact"]
    inner0, _ = _column_conditions(c, c["before"])
    inner1, along1 = _column_conditions(c, c["after"])
    assert np.abs(inner0).max() > 0.0
    assert np.linalg.norm(inner1) < 1e-5 * np.linalg.norm(inner0)
    assert len(along1) == 0 or np.abs(along1).max() < 1e-5 * np.abs(inner0).max()


@pytest.mark.parametrize("name, left", [("free_fall", 1e-3), ("dam_break", 2e-2)])
def test_default_correction_removes_most_of_the_defect(corrections, name, left):
    # the default's regularisation (1e-5) and its cap of 15 iterations a step, warm-started
    # from the last step's multipliers, leave a small share: measured 3.5e-4 (free fall,
    # after 0.05 s) and 6.7e-3 (the dam break at dx = 0.04 m, 0.2 s)
    c = corrections[name, "default"]
    inner0, _ = _column_conditions(c, c["before"])
    inner1, _ = _column_conditions(c, c["after"])
    assert np.linalg.norm(inner1) < left * np.linalg.norm(inner0)


def test_sbp_needs_the_projection_gradient_in_the_correction():
    with pytest.raises(CaseError, match=r"scheme.pressure_gradient.*needs 'projection'"):
        sphframe.prepare("still_tank", {"scheme.pressure_gradient": "corrected"})


def test_projection_gradient_needs_the_projection_step():
    with pytest.raises(CaseError, match=r"needs the pressure_projection step"):
        sphframe.prepare("still_tank", {"scheme.name": "paper",
                                        "scheme.pressure_gradient": "projection"})


def test_the_correction_is_reported(tmp_path):
    # The still tank's first 0.2 s (73 steps), a run.log line every step. Measured 25 December
    # 2026 with this run (`sphframe run still_tank --tf 0.2 --set output.log_every=1`): the
    # correction takes its cap of 15 iterations in every step (never the doubled 30 that a
    # misleading warm start allows), and leaves 8.9 % of the defect on average, 13.1 % at
    # most (falling to 1.0 % on average over 1-2 s). Bounds: the single cap, and the
    # residuals with a 12 % margin; the summary must be what run.log says.
    res = sphframe.run("still_tank", out=str(tmp_path), output__writers=[],
                       output__progress=False, tf=0.2, output__log_every=1)
    lines = (tmp_path / "run.log").read_text().splitlines()
    header = lines[1].split()
    assert header[-2:] == ["pressure_projection.sbp_iterations",
                           "pressure_projection.sbp_residual"]
    rows = np.array([ln.split()[-2:] for ln in lines if ln and not ln.startswith("#")], float)
    assert len(rows) == res.summary["steps"] == 73
    it = res.summary["solver"]["pressure_projection.sbp_iterations"]
    resid = res.summary["solver"]["pressure_projection.sbp_residual"]
    assert it["mean"] == pytest.approx(rows[:, 0].mean()) and it["max"] == rows[:, 0].max()
    assert resid["max"] == pytest.approx(rows[:, 1].max(), rel=1e-3)
    assert 0 < it["mean"] <= it["max"] <= 15
    assert resid["mean"] < 0.10 and resid["max"] < 0.15, resid


# The correction's column system is ill-conditioned where the surface meets a wall; unregularised
# and restarted from zero each step, its conjugate gradients diverged there (residual 16x
# the defect) and a mode grew at rest to 5e-4 m/s by 2 s. Regularised and warm-started, a
# tank at rest stays at ~1e-6 m/s (measured 1.13e-6 m/s at 2 s, 25 December 2026), taking
# its cap of 15 iterations every step with a residual falling from 9 % to 1 % of the defect.
@pytest.mark.validation  # a long run
def test_still_tank_stays_at_rest(tmp_path):
    res = sphframe.run("still_tank", out=str(tmp_path), output__writers=[],
                       output__progress=False, tf=2.0)
    p = res.particles
    assert np.abs(p.velocity[:p.n_fluid]).max() < 1e-4 * np.sqrt(9.81 * 0.5)


@pytest.mark.parametrize("film, falls", [(5, True), (0, False)], ids=["film_rule", "no_rule"])
def test_a_lone_particle_beside_a_wall_falls(tmp_path, film, falls):
    # One fluid particle beside the left wall, well above the water. The static walls
    # extrapolate its pressure hydrostatically into the wall particles beside it, which holds
    # it up: without the film rule it falls at 0.76 g here, and a jet sliding up a wall with
    # more wall around it climbs out of the tank (the default's 3-s dam break at
    # dx = 0.02 m, 1.4 s). With it (the default's 5), it falls freely.
    blocks = [{"lo_m": [0.0, 0.0], "hi_m": [1.0, 0.5]}, {"lo_m": [0.0, 0.64], "hi_m": [0.02, 0.66]}]
    t = 0.05
    res = sphframe.run("still_tank", out=str(tmp_path), output__writers=[], output__progress=False,
                       tf=t, fluid__blocks=blocks,
                       boundaries__tank__film_fluid_neighbours=film)
    p = res.particles
    lone = np.flatnonzero(p.position[:p.n_fluid, 1] > 0.55)
    assert len(lone) == 1
    vy = p.velocity[lone[0], 1]
    if falls:
        assert vy == pytest.approx(-9.81 * t, rel=0.01)
    else:
        assert vy > -0.9 * 9.81 * t
