"""What every test shares: the bundled plugins only.

A user may have plugin packages of their own installed beside sphframe (a law of theirs, a
writer). The tests check sphframe as it ships, and messages that list what is registered (the
laws a case may name, ``sphframe plugins``) must not change with what else is installed: in
the test process, entry points of other distributions are not loaded. Entry points that a
test installs itself (a broken plugin, the Casson example) are loaded as usual.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sphframe import plugins as _plugins

ROOT = Path(__file__).resolve().parents[1]

#: Entry-point names of other distributions, installed before the tests started.
THIRD_PARTY = frozenset(ep.name for ep in _plugins.installed_entry_points()
                        if ep.dist is None or ep.dist.name != "sphframe")


def _bundled_and_test_made():
    return [ep for ep in _real_entry_points() if ep.name not in THIRD_PARTY]


_real_entry_points = _plugins.installed_entry_points


@pytest.fixture(autouse=True)
def _bundled_plugins_only(monkeypatch):
    monkeypatch.setattr(_plugins, "installed_entry_points", _bundled_and_test_made)


@pytest.fixture(scope="session")
def casson_site(tmp_path_factory):
    """docs/examples/sphframe_casson installed (not editable) into a folder of its own, to put
    on PYTHONPATH: a user's law from a package of its own."""
    package = ROOT / "docs" / "examples" / "sphframe_casson"
    target = tmp_path_factory.mktemp("casson_site")
    source = tmp_path_factory.mktemp("casson_src") / "sphframe_casson"
    # a copy, so that the build leaves nothing in the repository
    shutil.copytree(package, source, ignore=shutil.ignore_patterns("build", "*.egg-info",
                                                                   "__pycache__"))
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                        str(target), str(source)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return target
