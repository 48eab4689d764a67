"""Rheology laws: eta(gamma_dot) against each formula over 8 decades of shear rate, clamps
included; a law that returns an invalid viscosity stops the run naming the law."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sphframe
from sphframe.plugins import Plugins

from helpers_plugins import registering

GAMMA = np.concatenate([[0.0], np.logspace(-4, 4, 161)])   # 1/s: rest, then 8 decades


def law(name, **params):
    cls = Plugins().rheology.get(name)
    full = {k: p.default for k, p in cls.params.items()}
    full.update(params)
    return cls(params=full)


def eta(name, **params):
    out = np.empty_like(GAMMA)
    law(name, **params).viscosity(GAMMA, out)
    return out


def plastic(g, tau_y, m):
    """tau_y (1 - exp(-m g)) / g, its limit tau_y m at g = 0 (written independently)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(g > 0, tau_y * (1.0 - np.exp(-m * g)) / np.where(g > 0, g, 1.0),
                        tau_y * m)


CASES = {
    "newtonian": (dict(mu_Pa_s=2.5e-3), lambda g, p: np.full_like(g, 2.5e-3)),
    "power_law thinning": (("power_law", dict(K_Pa_sn=0.8, n=0.5, gamma_dot_min_1_s=1e-2)),
                           lambda g, p: 0.8 * np.maximum(g, 1e-2) ** -0.5),
    "power_law thickening": (("power_law", dict(K_Pa_sn=0.02, n=1.5)),
                             lambda g, p: 0.02 * np.maximum(g, 1e-3) ** 0.5),
    "cross": (dict(eta0_Pa_s=10.0, eta_inf_Pa_s=0.01, lambda_s=0.5, m=0.8),
              lambda g, p: 0.01 + (10.0 - 0.01) / (1.0 + (0.5 * g) ** 0.8)),
    "carreau_yasuda": (dict(eta0_Pa_s=5.0, eta_inf_Pa_s=1e-3, lambda_s=2.0, n=0.4, a=1.5),
                       lambda g, p: 1e-3 + (5.0 - 1e-3) * (1.0 + (2.0 * g) ** 1.5) ** (-0.6 / 1.5)),
    "bingham": (dict(tau_y_Pa=20.0, mu_p_Pa_s=0.1, m_s=100.0),
                lambda g, p: 0.1 + plastic(g, 20.0, 100.0)),
    "herschel_bulkley": (dict(tau_y_Pa=5.0, K_Pa_sn=2.0, n=0.6, m_s=50.0),
                         lambda g, p: 2.0 * np.maximum(g, 1.0 / 50.0) ** -0.4
                         + plastic(g, 5.0, 50.0)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_each_law_follows_its_formula_over_eight_decades(case):
    spec, formula = CASES[case]
    name, params = spec if isinstance(spec, tuple) else (case, spec)
    got = eta(name, **params)
    want = formula(GAMMA, params)
    assert np.all(np.isfinite(got)) and np.all(got >= 0)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)


def test_clamps_and_limits():
    # power law: held at its value at gamma_dot_min below it, finite at rest
    e = eta("power_law", K_Pa_sn=1.0, n=0.5, gamma_dot_min_1_s=0.1)
    assert e[0] == e[GAMMA < 0.1].max() == pytest.approx(0.1 ** -0.5, rel=1e-14)
    # Bingham: tau_y m + mu_p at rest, tau_y/gamma + mu_p far above 1/m, continuous near the
    # series switch (m gamma = 1e-8)
    b = law("bingham", tau_y_Pa=20.0, mu_p_Pa_s=0.1, m_s=100.0)
    g = np.array([0.0, 0.99e-10, 1.01e-10, 1e3])
    out = np.empty(4)
    b.viscosity(g, out)
    assert out[0] == pytest.approx(0.1 + 2000.0, rel=1e-15)
    assert abs(out[1] - out[2]) / out[1] < 1e-9
    assert out[3] == pytest.approx(0.1 + 20.0 / 1e3, rel=1e-12)
    assert b.max_viscosity() == pytest.approx(2000.1)
    # Herschel-Bulkley with n = 1 is Bingham exactly
    hb = eta("herschel_bulkley", tau_y_Pa=20.0, K_Pa_sn=0.1, n=1.0, m_s=100.0)
    np.testing.assert_allclose(hb, eta("bingham", tau_y_Pa=20.0, mu_p_Pa_s=0.1, m_s=100.0),
                               rtol=1e-14)
    # Cross and Carreau-Yasuda: eta0 at rest, towards eta_inf at high rates
    c = eta("cross", eta0_Pa_s=10.0, eta_inf_Pa_s=0.01, lambda_s=0.5, m=1.0)
    assert c[0] == 10.0 and abs(c[-1] - 0.01) < 10.0 / (0.5 * 1e4)
    cy = eta("carreau_yasuda", eta0_Pa_s=5.0, eta_inf_Pa_s=0.0, lambda_s=2.0, n=1.0)
    assert np.allclose(cy, 5.0, rtol=1e-14)      # n = 1: Newtonian
    assert math.isinf(law("power_law", K_Pa_sn=1.0, n=1.5).max_viscosity())


def test_required_parameters_are_named():
    with pytest.raises(sphframe.CaseError) as info:
        sphframe.prepare("dam_break", {"dx": 0.05, "rheology": {"law": "bingham",
                                                                 "tau_y_Pa": 10.0}})
    assert "rheology.mu_p_Pa_s" in str(info.value) and "missing" in str(info.value)


class NaNLaw(sphframe.RheologyLaw):
    """A law with a bug: NaN at high shear rates."""

    def viscosity(self, gamma_dot, out):
        out[:] = np.where(gamma_dot > 0.5, np.nan, 1e-3)

    def max_viscosity(self):
        return 1e-3


def test_an_invalid_viscosity_stops_the_run_naming_the_law(tmp_path):
    with pytest.raises(sphframe.RunAborted) as info:
        sphframe.run("dam_break", plugins=[registering("rheology", "buggy", NaNLaw)], dx=0.05,
                     tf=0.3, out=str(tmp_path / "r"), rheology={"law": "buggy"},
                     output__progress=False)
    assert "rheology law 'buggy' returned eta = nan" in info.value.cause
    assert "must be finite and >= 0" in info.value.cause


def test_choosing_another_law_on_the_command_line_drops_the_old_parameters(capsys):
    from sphframe import cli
    rc = cli.main(["check", "dam_break", "--dx", "0.05", "--set", "rheology.law=power_law",
                   "--set", "rheology.K_Pa_sn=0.01", "--set", "rheology.n=0.8"])
    assert rc == 0, capsys.readouterr().err       # mu_Pa_s of the Newtonian case is gone
    rc = cli.main(["check", "dam_break", "--dx", "0.05", "--set", "rheology.law=power_law"])
    err = capsys.readouterr().err
    assert rc == 2 and "rheology.K_Pa_sn': missing" in err
    assert 'the override rheology.law="power_law" chose another law' in err
    sim = sphframe.prepare("dam_break", {"dx": 0.05, "rheology.law": "bingham",
                                         "rheology.tau_y_Pa": 5.0, "rheology.mu_p_Pa_s": 0.1,
                                         "rheology.m_s": 100.0})
    assert sim.case["rheology"] == {"law": "bingham", "tau_y_Pa": 5.0, "mu_p_Pa_s": 0.1,
                                    "m_s": 100.0}


def test_frame_0_shows_the_initial_viscosity_and_free_surface(tmp_path):
    import meshio
    out = tmp_path / "r"
    sphframe.run("dam_break", dx=0.05, tf=0.01, out=str(out), output__progress=False,
                 rheology={"law": "bingham", "tau_y_Pa": 5.0, "mu_p_Pa_s": 0.1, "m_s": 100.0})
    first = meshio.read(out / "frames" / "particles_00000.vtu")
    fluid = first.point_data["kind"] == 0
    # at rest: no shear, the Bingham fluid's viscosity at rest, mu_p + tau_y m
    assert np.all(first.point_data["shear_rate"][fluid] == 0.0)
    assert np.allclose(first.point_data["viscosity"][fluid], 0.1 + 5.0 * 100.0, rtol=1e-14)
    # the column's top row and its free side are marked, its inside is not
    y = first.points[fluid, 1]
    x = first.points[fluid, 0]
    marks = first.point_data["free_surface"][fluid]
    assert np.all(marks[y == y.max()] == 1.0) and np.all(marks[x == x.max()] == 1.0)
    inside = (y < y.max() - 0.1) & (x < x.max() - 0.1) & (x > 0.1) & (y > 0.1)
    assert inside.sum() > 50 and np.all(marks[inside] == 0.0)
