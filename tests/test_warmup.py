"""Compiling in parallel (sphframe.warmup): the manifest names kernels that exist with types
that decode, a warmed cache is what a later run loads, the shares balance."""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys

import pytest

from sphframe import warmup


def test_the_manifest_names_kernels_that_exist_with_their_argument_count():
    entries = warmup.load()
    assert len(entries) > 40, "the manifest is missing: python -m sphframe.warmup --record"
    kernels = {e["kernel"] for e in entries}
    for name in ("sphframe_isph.sbp:solve_columns", "sphframe.linalg:_pcg_normal",
                 "sphframe.neighbours:_search"):
        assert name in kernels
    import importlib
    for e in entries:
        module, name = e["kernel"].split(":")
        kernel = getattr(importlib.import_module(module), name)
        assert hasattr(kernel, "compile"), e["kernel"]
        params = inspect.signature(kernel.py_func).parameters
        assert len(e["args"]) == len(params), (e["kernel"], "the manifest is stale: "
                                               "python -m sphframe.warmup --record")
        [warmup.decode(a) for a in e["args"]]


def test_types_survive_the_round_trip():
    import numpy as np
    from numba import typeof

    from sphframe.neighbours import Pairs

    pairs = Pairs(np.zeros(2, np.int32), np.zeros((2, 3), np.int32), np.zeros((2, 3, 2)),
                  np.zeros((2, 3)), np.zeros((2, 3)), 0.1)
    values = [np.zeros((3, 2)), np.zeros(4, np.int8)[::2], 3, 2.5, True, pairs,
              (np.zeros(1, np.int64), 1), (1, 2)]
    for v in values:
        t = typeof(v)
        back = warmup.decode(json.loads(json.dumps(warmup.encode(t))))
        assert back == t, (t, back)
    ro = np.zeros(3)
    ro.flags.writeable = False
    assert warmup.decode(warmup.encode(typeof(ro))) == typeof(ro)


def test_shares_cover_every_entry_once_and_balance_the_seconds():
    entries = [{"kernel": f"m:k{i}", "seconds": s} for i, s in enumerate(
        [8.0, 1.0, 1.0, 1.0, 4.0, 3.0, 0.5, 0.5])]
    parts = warmup.shares(entries, 2)
    flat = [e["kernel"] for p in parts for e in p]
    assert sorted(flat) == sorted(e["kernel"] for e in entries)
    loads = [sum(e["seconds"] for e in p) for p in parts]
    assert abs(loads[0] - loads[1]) <= 1.0
    for p in parts:  # each share keeps the manifest's (call) order
        idx = [int(e["kernel"][3:]) for e in p]
        assert idx == sorted(idx)


def test_a_warmed_cache_is_what_the_next_process_loads(tmp_path):
    """compile_entries writes numba's cache: a later process finds the kernel there and
    compiles nothing."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               SPHFRAME_COMPILE_HELPER="0")
    entry = {"kernel": "sphframe.linalg:_dot",
             "args": [{"array": ["float64", 1, "C", True]}] * 2
             + [{"array": ["float64", 2, "C", True]}]}
    warm = ("import json, sys; from sphframe import warmup; "
            "print(warmup.compile_entries([json.loads(sys.argv[1])]))")
    out = subprocess.run([sys.executable, "-c", warm, json.dumps(entry)], env=env,
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(1, 0)"
    use = ("import numpy as np; from sphframe import linalg; "
           "a = np.arange(5.0); print(linalg._dot(a, a, np.zeros((16, 2)))); "
           "s = linalg._dot.stats; "
           "print(sum(s.cache_hits.values()), sum(s.cache_misses.values()))")
    out = subprocess.run([sys.executable, "-c", use], env=env, capture_output=True,
                         text=True, check=True)
    value, stats = out.stdout.strip().splitlines()
    assert float(value) == 30.0
    assert stats.split() == ["1", "0"], "the kernel was not loaded from the warmed cache"


def test_warmup_refuses_a_bad_job_count(capsys):
    from sphframe.cli import main

    assert main(["warmup", "--jobs", "0"]) == 2
    assert "--jobs: 0" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["0"])
def test_the_helper_stays_off_when_asked(monkeypatch, value):
    monkeypatch.setenv("SPHFRAME_COMPILE_HELPER", value)
    monkeypatch.setattr(warmup.assist, "_on", False, raising=False)
    warmup.assist()
    assert warmup.assist._on is False
