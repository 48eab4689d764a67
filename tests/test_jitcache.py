"""The numba cache guard (sphframe.jitcache): a changed helper in another file is never run
stale from the cache, and sphframe's own kernels carry the guard."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from sphframe import jitcache

HELPER = """
from numba import njit


@njit(cache=True, inline="always")
def value():
    return {value}
"""

CALLER = """
from numba import njit

from .helper import value


@njit(cache=True)
def twice():
    return 2 * value()
"""


def _package(tmp_path, name, guarded):
    pkg = tmp_path / name
    pkg.mkdir()
    init = "import sphframe.jitcache\nsphframe.jitcache.guard(__path__[0])\n" if guarded else ""
    (pkg / "__init__.py").write_text(init)
    (pkg / "helper.py").write_text(HELPER.format(value=1))
    (pkg / "caller.py").write_text(CALLER)
    return pkg


def _run(tmp_path, name):
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", f"import {name}.caller as c; print(c.twice())"],
                         env=env, cwd=tmp_path, capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


def _edit_helper(pkg, value):
    time.sleep(0.01)  # a new modification time even on coarse clocks
    (pkg / "helper.py").write_text(HELPER.format(value=value))


@pytest.mark.parametrize("guarded", [False, True], ids=["numba-alone", "guarded"])
def test_an_inlined_helper_change_reaches_its_caller(tmp_path, guarded):
    name = f"stale_{'guarded' if guarded else 'plain'}"
    pkg = _package(tmp_path, name, guarded)
    assert _run(tmp_path, name) == 2
    assert _run(tmp_path, name) == 2  # loaded from the cache
    assert list(pkg.glob("__pycache__/caller.twice-*.nbi")), "the caller was not cached"
    _edit_helper(pkg, 5)
    result = _run(tmp_path, name)
    if guarded:
        assert result == 10, "the guarded caller ran the old helper from its cache"
    else:
        # numba's own behaviour, the reason for the guard: if this ever fails, numba tracks
        # dependencies itself and the guard may go
        assert result == 2


def test_sphframe_kernels_carry_the_tree_stamp():
    from sphframe import linalg
    import sphframe_isph.projection as projection

    for kernel in (linalg._dot, projection._assemble_gradient_rows):
        locator = kernel._cache._impl.locator
        assert isinstance(locator, jitcache.TreeStampedLocator)
        assert locator.get_source_stamp()[1] == jitcache.install()


def test_the_digest_follows_content_not_time(tmp_path):
    (tmp_path / "a").mkdir()
    f = tmp_path / "a" / "m.py"
    f.write_text("x = 1\n")
    d1 = jitcache.tree_digest([tmp_path / "a"])
    os.utime(f, (1.0, 1.0))
    assert jitcache.tree_digest([tmp_path / "a"]) == d1
    f.write_text("x = 2\n")
    d2 = jitcache.tree_digest([tmp_path / "a"])
    assert d2 != d1
    (tmp_path / "a" / "n.py").write_text("")
    assert jitcache.tree_digest([tmp_path / "a"]) not in (d1, d2)


UNCACHABLE = """
import ctypes
import ctypes.util

from numba import njit

_libm = ctypes.CDLL(ctypes.util.find_library("m"))
_cos = _libm.cos
_cos.restype = ctypes.c_double
_cos.argtypes = (ctypes.c_double,)


@njit(cache=True)
def cos(x):
    return _cos(x)
"""


def test_a_kernel_numba_cannot_cache_warns_and_runs(tmp_path):
    # numba reads the locator's private ``_py_file`` when it warns that a kernel cannot be
    # cached (here: a ctypes pointer, a dynamic global); the guard's locator once lacked it
    # and the run stopped with an AttributeError (seen with NUMBA_OPT=0)
    pkg = tmp_path / "uncachable"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(
        "import sphframe.jitcache\nsphframe.jitcache.guard(__path__[0])\n")
    (pkg / "k.py").write_text(UNCACHABLE)
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", "import uncachable.k as k; print(k.cos(0.0))"],
                         env=env, cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert float(out.stdout.split()[-1]) == 1.0
    assert "Cannot cache compiled function" in out.stderr
