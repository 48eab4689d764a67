"""Fuzzed case files (hypothesis): whatever a case file holds, `sphframe check` either accepts it
(exit 0) or refuses it with one line naming the file (exit 2): never a traceback, a hang or an
allocation beyond the memory check.

Each example mutates a valid case (the dam break at dx = 0.05 m, memory limit 0.01 GiB so that
a fuzzed spacing is refused before it allocates much): up to four keys set to values of the
wrong type, extreme, non-finite, unicode, nested or missing, sections removed, unknown keys
and sections added.
"""

from __future__ import annotations

import contextlib
import io
import math
import tempfile
import tomllib
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sphframe import cli
from sphframe.case import CORE_SCHEMA, toml_key, toml_value

ROOT = Path(__file__).resolve().parents[1]
BASE = tomllib.loads((ROOT / "cases" / "dam_break.toml").read_text())
BASE["particles"]["dx_m"] = 0.05
BASE.setdefault("run", {})["memory_limit_gib"] = 0.01

KNOWN = ([f"{s}.{k}" for s, spec in CORE_SCHEMA.items() for k in spec]
         + ["fluid.blocks", "boundaries.tank.size_m", "boundaries.tank.origin_m",
            "boundaries.tank.layers", "boundaries.tank.wall_pressure", "rheology.mu_Pa_s",
            "steps.pressure_projection.rtol", "steps.pressure_projection.max_iterations",
            "steps.xsph.velocity_epsilon", "steps.shifting.coefficient",
            "writers.vtu.exclude", "writers.vtu.binary", "scheme.steps", "output.writers"])

scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-2 ** 63, max_value=2 ** 63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1, 1e-300, 1e300, -0.0, 2 ** 31, 0.02, 1.2, 0.6, 3, 1e-9]),
    st.text(max_size=12),
    st.sampled_from(["", "tank", "vtu", "newtonian", "fixed", "adaptive", "cubic_spline",
                     "static", "../x", "é", "∞", "\u202e", "default", "paper"]),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6)
keys = st.one_of(st.sampled_from(KNOWN), st.text(min_size=1, max_size=10).map(
    lambda k: f"{k}"), st.sampled_from(KNOWN).map(lambda k: k + "x"))
mutation = st.tuples(keys, st.one_of(st.none(), values))


def _set(case: dict, dotted: str, value) -> None:
    parts = dotted.split(".")
    node = case
    for p in parts[:-1]:
        if not isinstance(node.get(p), dict):
            node[p] = {}
        node = node[p]
    if value is None:
        node.pop(parts[-1], None)
    else:
        node[parts[-1]] = value


def _toml(case: dict) -> str:
    """A TOML text for a fuzzed case (tables as inline tables: any nesting)."""
    lines = []
    for k, v in case.items():
        lines.append(f"{toml_key(k)} = {toml_value(v)}")
    return "\n".join(lines) + "\n"


@settings(max_examples=500, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.lists(mutation, min_size=1, max_size=4))
def test_a_fuzzed_case_is_accepted_or_refused_in_one_line(mutations):
    import copy
    case = copy.deepcopy(BASE)
    for key, value in mutations:
        _set(case, key, value)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzzed.toml"
        try:
            text = _toml(case)
        except TypeError:
            return
        path.write_text(text, encoding="utf-8")
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            rc = cli.main(["check", str(path)])
    msg = err.getvalue()
    assert "Traceback" not in msg
    assert rc in (0, 2), (rc, msg, mutations)
    lines = msg.strip().splitlines()
    assert len(lines) == 1, (msg, mutations)
    if rc == 2:
        assert lines[0].startswith("sphframe: error: ") or lines[0].startswith(
            "sphframe: plugin error: "), msg
        assert str(path) in lines[0], (msg, mutations)


def test_the_fuzzer_keeps_a_valid_case_valid():
    """The base case is valid, so a mutation that is refused was refused for its own sake."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "base.toml"
        path.write_text(_toml(BASE))
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            assert cli.main(["check", str(path)]) == 0, err.getvalue()
    assert math.isclose(BASE["particles"]["dx_m"], 0.05)
