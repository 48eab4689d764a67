"""The worked plugin example of docs/plugins.md (docs/examples/sponge_plugin.py) runs and does
what the guide says: v <- v exp(-rate dt) inside the strip, nothing outside."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

import sphframe
from sphframe import FLUID, WALL, CaseError, Context, Kernel, Operator, hookimpl
from sphframe.particles import concatenate

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "docs" / "examples" / "sponge_plugin.py"
STILL = ROOT / "cases" / "still_tank_paper.toml"
STEPS = ["body_force", "viscosity", "move_intermediate", "continuity", "pressure_explicit",
         "pressure_correction", "xsph", "move_final"]


@pytest.fixture(scope="module")
def sponge():
    name = "sphframe_sponge_docs_example"
    spec = importlib.util.spec_from_file_location(name, EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(name, None)


@pytest.fixture(autouse=True)
def _no_disabled_plugins(monkeypatch):
    monkeypatch.delenv("SPHFRAME_DISABLE_PLUGINS", raising=False)


def test_operator_on_a_hand_made_particle_set(sponge):
    """The operator alone: exact factor inside [x0, x1], untouched outside and on walls."""
    x = np.linspace(0.0, 1.0, 11)
    fluid = {"kind": FLUID, "position": np.stack([x, np.zeros_like(x)], axis=1),
             "velocity": np.tile([2.0, -1.0], (len(x), 1))}
    wall = {"kind": WALL, "position": np.array([[0.5, -0.1]]), "velocity": np.array([[3.0, 0.0]])}
    p = concatenate(2, [wall, fluid])                 # fluid comes first whatever the order
    ctx = Context(dim=2, dx_m=0.1, h_m=0.13, kernel=Kernel("cubic_spline", 2, 0.13),
                  rho0_kg_m3=1000.0, gravity_m_s2=np.array([0.0, -9.81]), case={}, source="test")
    op = sponge.Sponge(params={"x0_m": 0.25, "x1_m": 0.65, "rate_1_s": 20.0}, ctx=ctx)
    dt = 1e-3
    assert op(p, None, dt) is p
    inside = (p.position[:, 0] >= 0.25) & (p.position[:, 0] <= 0.65) & (p.kind == FLUID)
    factor = math.exp(-20.0 * dt)
    assert op.damped == inside.sum() == 4                 # x = 0.3, 0.4, 0.5, 0.6
    assert np.allclose(p.velocity[inside], np.array([2.0, -1.0]) * factor, rtol=0, atol=1e-15)
    assert np.all(p.velocity[~inside & (p.kind == FLUID)] == [2.0, -1.0])
    assert np.all(p.velocity[p.kind == WALL] == [3.0, 0.0])


class RecordVelocity(Operator):
    """Test helper: copies the velocity into ``velocity_before`` (run just before the sponge)."""

    reads = ("velocity",)
    writes = ("velocity_before",)
    declares = {"velocity_before": "dim"}

    def __call__(self, p, nbrs, dt):
        p["velocity_before"][:] = p.velocity
        return p


class Recorder:
    @hookimpl
    def sphframe_register_operators(self, registry):
        registry.add("record_velocity", RecordVelocity)


def test_sponge_in_a_full_run(sponge, tmp_path):
    """still_tank with the paper's scheme plus the sponge: after the last step the fluid in the
    strip has exactly exp(-rate dt) times the velocity it had before the sponge step."""
    rate, x0, x1 = 200.0, 0.6, 1.0
    res = sphframe.run(str(STILL), plugins=[sponge, Recorder()], dx=0.05, tf=1.0,
                       run__max_steps=4, output__writers=[], output__progress=False,
                       out=str(tmp_path / "r"),
                       scheme__steps=STEPS + ["record_velocity", "sponge"],
                       steps__sponge={"x0_m": x0, "x1_m": x1, "rate_1_s": rate})
    s = res.summary
    assert s["status"] == "completed" and s["steps"] == 4 and s["wall_corrections"] == 0
    assert res.case["steps"]["sponge"] == {"x0_m": x0, "x1_m": x1, "rate_1_s": rate}
    p = res.particles
    nf = p.n_fluid
    pos, v, before = p.position[:nf], p.velocity[:nf], p["velocity_before"][:nf]
    inside = (pos[:, 0] >= x0) & (pos[:, 0] <= x1)
    assert 0 < inside.sum() < nf
    factor = math.exp(-rate * s["dt_s"])
    assert np.allclose(v[inside], before[inside] * factor, rtol=1e-12, atol=0)
    assert np.array_equal(v[~inside], before[~inside])
    assert np.abs(before[inside]).max() > 0          # the test would be empty otherwise
    # the resolved case written to the output folder lists the sponge and its parameters
    text = (res.out_dir / "case.toml").read_text()
    assert '"sponge"' in text and "[steps.sponge]" in text and "rate_1_s = 200.0" in text


def test_sponge_parameters_are_checked(sponge):
    with pytest.raises(CaseError) as info:
        sphframe.prepare(str(STILL), {"scheme.steps": STEPS + ["sponge"],
                                      "steps.sponge": {"x0_m": 0.5}}, plugins=[sponge])
    assert info.value.key == "steps.sponge.x1_m" and "missing" in str(info.value)
    with pytest.raises(CaseError) as info:
        sphframe.prepare(str(STILL), {"scheme.steps": STEPS + ["sponge"],
                                      "steps.sponge": {"x0_m": 0.5, "x1_m": 0.4}},
                         plugins=[sponge])
    assert info.value.key == "steps.sponge.x1_m" and "must exceed" in str(info.value)
    with pytest.raises(CaseError) as info:
        sphframe.prepare(str(STILL), {"scheme.steps": STEPS + ["sponge"],
                                      "steps.sponge.rate": 1.0}, plugins=[sponge])
    assert "did you mean 'rate_1_s'" in str(info.value)


def test_guide_shows_the_example_file_verbatim():
    """docs/plugins.md embeds docs/examples/sponge_plugin.py; the two must not drift apart."""
    guide = (ROOT / "docs" / "plugins.md").read_text()
    code = EXAMPLE.read_text().rstrip("\n")
    assert f"```python\n{code}\n```" in guide


def test_plugin_guide_lists_every_operator_with_its_signature():
    # section 7 of docs/plugins.md is the reference plugin authors copy from: each public
    # compiled operator appears there with exactly the arguments it takes
    import inspect
    import re

    from sphframe import operators as op

    doc = (ROOT / "docs" / "plugins.md").read_text()
    listed = {m.group(1): [a.strip() for a in m.group(2).split(",")]
              for m in re.finditer(r"\| `(\w+)\(([^)]*)\)` \|", doc)}
    public = {name for name, f in vars(op).items()
              if not name.startswith("_") and callable(f) and getattr(f, "__module__", "") == op.__name__}
    assert public - set(listed) == set(), "operators missing from docs/plugins.md"
    for name in public:
        f = getattr(op, name)
        params = list(inspect.signature(getattr(f, "py_func", f)).parameters)
        assert listed[name] == params, f"docs/plugins.md shows {name}({', '.join(listed[name])})"
