"""A scheme is one declared object: `sphframe schemes` shows it whole, the plugins' own
defaults are the default scheme's, a value two steps share is set once at the scheme level,
and no plugin reads another's configuration."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import sphframe
from sphframe import CaseError, cli
from sphframe.case import scheme_values
from sphframe.params import REQUIRED
from sphframe.plugins import Plugins

ROOT = Path(__file__).resolve().parents[1]


def _cli(capsys, *argv):
    rc = cli.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out + out.err


def test_the_default_scheme_is_the_plugins_own_defaults():
    plugins = Plugins()
    values = scheme_values(plugins, "default")
    for step, table in values["steps"]:
        for key, (value, default) in table.items():
            assert value == default, (step, key, value, default)
    for key, (value, default, _) in values["shared"].items():
        assert value == default, (key, value, default)
    assert values["boundaries"] == {}        # the tank's own defaults are the default's walls


def test_schemes_lists_every_registered_scheme(capsys):
    rc, text = _cli(capsys, "schemes")
    assert rc == 0
    for name in Plugins().schemes.names():
        assert re.search(rf"^{name}\s+\S", text, re.M), name


@pytest.mark.parametrize("name", ["default", "paper", "projection", "ppe"])
def test_schemes_name_prints_every_step_with_every_value(capsys, name):
    plugins = Plugins()
    rc, text = _cli(capsys, "schemes", name)
    assert rc == 0, text
    scheme = plugins.schemes.get(name)
    headers = re.findall(r"^(\d+)\. \[steps\.(\w+)\]", text, re.M)
    assert [s for _, s in headers] == list(scheme.steps)      # every step, in order
    assert [int(n) for n, _ in headers] == list(range(1, len(scheme.steps) + 1))
    blocks = re.split(r"^\d+\. \[steps\.", text, flags=re.M)[1:]
    for (step, table), block in zip(scheme_values(plugins, name)["steps"], blocks):
        for key, (value, default) in table.items():
            line = re.search(rf"^    {key}\s+= (.*)$", block, re.M)
            assert line, (step, key)
            marked = "this scheme's" in line.group(1)
            assert marked == (value != default and default is not REQUIRED), (step, key)
    for key in scheme_values(plugins, name)["shared"]:
        assert re.search(rf"^    {key}\s+= ", text, re.M), key


def test_the_paper_scheme_shows_the_values_it_sets(capsys):
    rc, text = _cli(capsys, "schemes", "paper")
    assert rc == 0
    assert re.search(r'pressure_gradient\s+= "symmetric"\s+# this scheme\'s; the plugin '
                     r'default is "projection"', text)
    assert re.search(r'velocity\s+= "intermediate"\s+# this scheme\'s', text)
    assert re.search(r'wall_pressure\s+= "solved"\s+# this scheme\'s', text)


def test_an_unknown_scheme_is_refused_with_the_known_ones(capsys):
    rc, text = _cli(capsys, "schemes", "papr")
    assert rc == 2
    assert "'papr'" in text and "did you mean 'paper'" in text and "known: default" in text


def test_a_shared_value_is_set_once_and_reaches_every_step_that_reads_it():
    sim = sphframe.prepare("still_tank", {"scheme.max_correction_gain": 2.5})
    readers = {op.name: op.p["max_correction_gain"] for op in sim.ops
               if "max_correction_gain" in type(op).shared_params}
    assert readers == {"pressure_projection": 2.5, "pressure_correction": 2.5}
    assert sim.case["scheme"]["max_correction_gain"] == 2.5


@pytest.mark.parametrize("key, value, says", [
    ("steps.pressure_projection.max_correction_gain", 2.0,
     r"steps.pressure_projection.max_correction_gain.*share.*set it once as "
     r"scheme.max_correction_gain"),
    ("steps.pressure_correction.gradient", "symmetric",
     r"steps.pressure_correction.gradient.*now scheme.pressure_gradient"),
    ("time.viscous", 0.1, r"time.viscous.*now steps.viscosity.dt_coefficient"),
    ("scheme.max_correction_gain", 0.5, r"scheme.max_correction_gain.*> 1"),
    ("scheme.pressure_gradient", "sym", r"scheme.pressure_gradient.*'sym'.*'symmetric'"),
])
def test_a_shared_value_in_the_wrong_place_is_refused(key, value, says):
    with pytest.raises(CaseError, match=says):
        sphframe.prepare("still_tank", {key: value})


def test_a_shared_value_of_no_listed_step_is_an_unknown_key():
    # the paper's steps read no pressure_projection; still_tank_paper's explicit pressure
    # and correction read max_correction_gain and pressure_gradient, nothing else
    with pytest.raises(CaseError, match=r"scheme.smoothing.*unknown key.*max_correction_gain"):
        sphframe.prepare("still_tank_paper", {"scheme.smoothing": 0.1})


def test_no_plugin_reads_another_steps_or_the_schemes_raw_configuration():
    # what a step needs from the scheme comes as ctx.steps or a shared value, never by
    # reading the case's [steps.*] or [scheme] tables
    raw = re.compile(r"""\.case(\.get\(|\[)\s*["'](steps|scheme|boundaries)["']""")
    hits = [f"{path.relative_to(ROOT)}:{n}" for path in (ROOT / "plugins").rglob("*.py")
            for n, line in enumerate(path.read_text().splitlines(), 1) if raw.search(line)]
    assert hits == []
