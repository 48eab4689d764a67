"""A non-editable install (a wheel, as `pip install .` builds) finds its plugins and the
bundled cases without the source tree."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.validation  # a long run
def test_a_wheel_install_registers_the_bundled_cases(tmp_path):
    wheels, site = tmp_path / "wheels", tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                        "-q", "-w", str(wheels), str(ROOT)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    wheel = next(wheels.glob("sphframe-*.whl"))
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                        str(site), str(wheel)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    probe = ("import sphframe, sphframe_cases; from sphframe.plugins import Plugins; "
             "from sphframe import warmup; "
             "print(sphframe.__file__); print(sphframe_cases.cases_dir()); "
             "print(' '.join(Plugins().cases.names())); print(len(warmup.load()))")
    env = {**os.environ, "PYTHONPATH": str(site)}
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                       cwd=tmp_path, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    module, cases, names, manifest = r.stdout.strip().splitlines()
    assert int(manifest) > 40, "the wheel lacks sphframe/compile_manifest.json"
    assert Path(module).is_relative_to(site) and Path(cases).is_relative_to(site)
    assert set(names.split()) == {p.stem for p in (ROOT / "cases").glob("*.toml")}
    r = subprocess.run([sys.executable, "-m", "sphframe.cli", "check", "dam_break", "--dx",
                        "0.05"], capture_output=True, text=True, cwd=tmp_path, env=env,
                       timeout=300)
    assert r.returncode == 0 and "valid" in r.stderr, r.stderr
