"""A rheology law from a package of its own (docs/examples/sphframe_casson), installed with pip
and found through the `sphframe` entry-point group, as a user's would be."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "docs" / "examples" / "sphframe_casson"


@pytest.fixture
def site(casson_site):
    """The package installed (not editable) into a folder of its own (tests/conftest.py)."""
    return casson_site


def _run(site, *args, cwd):
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run([sys.executable, "-m", "sphframe.cli", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=600)


def test_the_installed_law_is_listed_and_runs_a_case(site, tmp_path):
    r = _run(site, "plugins", "casson", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "casson: rheology law (rheology), from plugin 'casson'" in r.stdout
    assert "tau_y_Pa" in r.stdout and "mu_inf_Pa_s" in r.stdout
    out = tmp_path / "r"
    # the channel case with a Casson fluid whose yield stress is a fifth of the wall shear
    # stress rho F L / 2 = 1e-4 Pa (dt below the explicit viscous limit at rest)
    tau_y, mu_inf, m = 2e-5, 1e-3, 100.0
    r = _run(site, "run", "poiseuille", "--tf", "0.02", "--dt", "5e-5", "--out", str(out),
             "--set", "rheology.law=casson", "--set", f"rheology.tau_y_Pa={tau_y}",
             "--set", f"rheology.mu_inf_Pa_s={mu_inf}", "--set", f"rheology.m_s={m}",
             "--set", "output.progress=false", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    import meshio
    last = meshio.read(sorted((out / "frames").glob("particles_0*.vtu"))[-1])
    fluid = last.point_data["kind"] == 0
    g = last.point_data["shear_rate"][fluid]
    eta = last.point_data["viscosity"][fluid]
    x = m * g
    yield_part = np.where(x < 1e-8, tau_y * m, tau_y * -np.expm1(-x) / np.where(g > 0, g, 1))
    np.testing.assert_allclose(eta, (np.sqrt(yield_part) + np.sqrt(mu_inf)) ** 2, rtol=1e-6)
    assert eta.max() > 1.2 * eta.min() > mu_inf    # sheared at the walls, near rest inside
    u = last.point_data["velocity"][fluid, 0]
    assert u.max() > 0 and np.all(u >= -1e-12)       # it flows, down the body force


def test_the_plugin_guide_shows_the_package_verbatim():
    guide = (ROOT / "docs" / "plugins.md").read_text()
    for path, lang in ((PACKAGE / "pyproject.toml", "toml"),
                       (PACKAGE / "sphframe_casson" / "__init__.py", "python")):
        assert f"```{lang}\n{path.read_text().rstrip()}\n```" in guide, path
