"""A rheology law from a package of its own (docs/examples/sphframe_casson), installed with pip
and found through the `sphframe` entry-point group, as a user's would be."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "docs" / "examples" / "sphframe_casson"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The package installed (not editable) into a folder of its own."""
    target = tmp_path_factory.mktemp("casson_site")
    source = tmp_path_factory.mktemp("casson_src") / "sphframe_casson"
    # a copy, so that the build leaves nothing in the repository
    shutil.copytree(PACKAGE, source, ignore=shutil.ignore_patterns("build", "*.egg-info",
                                                                   "__pycache__"))
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                        str(target), str(source)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return target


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
    r = _run(site, "run", "dam_break", "--dx", "0.05", "--tf", "0.05", "--out", str(out),
             "--set", "rheology.law=casson", "--set", "rheology.tau_y_Pa=2.0",
             "--set", "rheology.mu_inf_Pa_s=0.05", "--set", "output.progress=false",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    import meshio
    last = meshio.read(sorted((out / "frames").glob("particles_0*.vtu"))[-1])
    fluid = last.point_data["kind"] == 0
    g = last.point_data["shear_rate"][fluid]
    eta = last.point_data["viscosity"][fluid]
    x = 100.0 * g
    yield_part = np.where(x < 1e-8, 2.0 * 100.0, 2.0 * -np.expm1(-x) / np.where(g > 0, g, 1))
    np.testing.assert_allclose(eta, (np.sqrt(yield_part) + np.sqrt(0.05)) ** 2, rtol=1e-6)
    assert eta.max() > eta.min() > 0.05       # a yield-stress fluid: viscosity varies


def test_the_plugin_guide_shows_the_package_verbatim():
    guide = (ROOT / "docs" / "plugins.md").read_text()
    for path, lang in ((PACKAGE / "pyproject.toml", "toml"),
                       (PACKAGE / "sphframe_casson" / "__init__.py", "python")):
        assert f"```{lang}\n{path.read_text().rstrip()}\n```" in guide, path
