"""A periodic axis in a full run: a water layer moving through the seam of a periodic tank."""

from __future__ import annotations

import numpy as np
import pytest

import sphframe
from sphframe.api import make_output_dir

L, DEPTH, DX, U = 0.4, 0.2, 0.02, 0.5


def _layer(tmp_path, tf):
    overrides = {"case.name": "periodic_layer", "particles.dx_m": DX, "time.end_s": tf,
                 "scheme.name": "projection", "periodic.x_m": [0.0, L],
                 "fluid.blocks": [{"lo_m": [0.0, 0.0], "hi_m": [L, DEPTH]}],
                 "boundaries.tank": {"origin_m": [0.0, 0.0], "size_m": [L, 0.4]},
                 "output.progress": False, "output.dir": str(tmp_path / "r")}
    sim = sphframe.prepare("still_tank", overrides)
    p = sim.particles
    p.velocity[: p.n_fluid, 0] = U            # the whole layer moves along x
    make_output_dir(sim)
    return sim


def test_a_layer_moves_through_the_seam_and_stays_hydrostatic(tmp_path):
    # to 0.5 s: 0.25 m of travel, so that most particles cross the seam. (After 0.7 s the
    # plain projection's grid-scale mode near a moving free surface appears, +-0.02 m/s
    # across the layer away from the seam: the scheme's, not the seam's.)
    sim = _layer(tmp_path, tf=0.5)
    p = sim.particles
    nf = p.n_fluid
    ids = p.id[:nf].copy()
    x0 = {i: x for i, x in zip(ids, p.position[:nf, 0])}
    summary = sim.run()
    assert summary["status"] == "completed" and summary["fluid_mass"] == pytest.approx(
        1000.0 * L * DEPTH)
    assert summary["wall_corrections"] == 0 and summary["fluid_outside_walls"] == 0
    x = p.position[:nf, 0]
    assert x.min() >= 0.0 and x.max() < L          # wrapped into the period
    # every particle moved U t = 0.25 m along x, through the seam for those that started
    # beyond x = 0.15 m
    moved = np.array([(x[k] - x0[i]) % L for k, i in enumerate(p.id[:nf])])
    assert np.all(np.abs(moved - U * 0.5) < 0.01)
    assert np.sum(np.array([x0[i] for i in p.id[:nf]]) > L - U * 0.5) > 0.5 * nf
    u = p.velocity[:nf]
    assert u[:, 0].mean() == pytest.approx(U, rel=0.02)
    assert np.abs(u[:, 1]).max() < 4e-3 * U          # measured 0.96 mm/s (0.19 % of U)
    bottom = p.position[:nf, 1] < DX
    hydro = 1000.0 * 9.81 * (DEPTH - DX / 2 - p.position[:nf, 1][bottom])
    assert p.pressure[:nf][bottom].mean() / hydro.mean() == pytest.approx(1.0, abs=0.03)


def test_the_surface_correction_is_refused_across_a_seam(tmp_path):
    overrides = {"particles.dx_m": DX, "periodic.x_m": [0.0, L],
                 "fluid.blocks": [{"lo_m": [0.0, 0.0], "hi_m": [L, DEPTH]}],
                 "boundaries.tank": {"origin_m": [0.0, 0.0], "size_m": [L, 0.4]}}
    with pytest.raises(sphframe.CaseError, match="surface_correction"):
        sphframe.prepare("still_tank", overrides)
    overrides["boundaries.tank"] = {"origin_m": [0.0, 0.0], "size_m": [0.38, 0.4]}
    overrides["scheme.name"] = "projection"
    with pytest.raises(sphframe.CaseError, match="must span the period"):
        sphframe.prepare("still_tank", overrides)
