"""The plugin system: entry points, extra plugins, hook validation, duplicate names,
disabling plugins, and the scheduler's field check of a pipeline."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import pytest

import sphframe
from sphframe import CaseError, Operator, Param, PluginError, Plugins, hookimpl

from helpers_plugins import refusal, registering

ROOT = Path(__file__).resolve().parents[1]
STILL = ROOT / "cases" / "still_tank_paper.toml"
STEPS = list(Plugins().schemes.get("paper").steps)  # the paper's scheme, as registered


def cli_env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "SPHFRAME_DISABLE_PLUGINS"}
    env.update(extra)
    return env


@pytest.fixture(autouse=True)
def _no_disabled_plugins(monkeypatch):
    monkeypatch.delenv("SPHFRAME_DISABLE_PLUGINS", raising=False)


def tiny(tmp_path, **more) -> dict:
    """Overrides for a run of a few steps that writes no frames."""
    return {"dx": 0.05, "run__max_steps": 3, "output__writers": [], "out": str(tmp_path / "out"),
            "output__progress": False, **more}


# ------------------------------------------------------------------ the standard plugins
def test_standard_plugins_come_from_the_entry_points():
    pl = Plugins()
    assert set(STEPS) <= set(pl.operators.names())
    assert "newtonian" in pl.rheology
    assert "tank" in pl.boundaries
    assert "vtu" in pl.writers
    assert {"dam_break", "still_tank"} <= set(pl.cases.names())
    assert {"isph", "rheology", "walls", "vtu", "cases"} <= set(pl.plugin_names())
    who = {(e.plugin, e.name) for e in pl.operators.entries()}
    assert ("isph", "xsph") in who
    assert pl.boundaries.entries()[0].plugin == "walls"


def test_no_entry_points_means_empty_registries():
    pl = Plugins(entry_points=False)
    assert len(pl.operators) == 0 and len(pl.cases) == 0


# ------------------------------------------------------------------ a test plugin that runs
class CountCalls(Operator):
    """Counts its calls and adds a known velocity to the fluid."""

    reads = ("velocity",)
    writes = ("velocity",)
    params = {"kick_m_s": Param(0.0, "velocity added to every fluid particle each call")}

    def __call__(self, p, nbrs, dt):
        self.ctx.extras.setdefault("calls", []).append((p.n, dt))
        p.velocity[: p.n_fluid, 0] += self.p["kick_m_s"]
        return p


class CountingPlugin:
    def __init__(self):
        self.step_ends = 0
        self.configured = None

    @hookimpl
    def sphframe_register_operators(self, registry):
        registry.add("count_calls", CountCalls)

    @hookimpl
    def sphframe_configure(self, case):
        self.configured = case["steps"].get("count_calls")

    @hookimpl
    def sphframe_step_end(self, sim):
        self.step_ends += 1
        self.calls_seen = len(sim.ctx.extras["calls"])

    @hookimpl
    def sphframe_run_end(self, sim, summary):
        summary["count_calls"] = len(sim.ctx.extras["calls"])
        summary["vx_mean"] = float(sim.particles.velocity[: sim.particles.n_fluid, 0].mean())


def test_plugin_operator_is_run_by_the_scheduler(tmp_path):
    plug = CountingPlugin()
    res = sphframe.run(str(STILL), plugins=[plug], scheme__steps=STEPS + ["count_calls"],
                       steps__count_calls__kick_m_s=10.0, **tiny(tmp_path))
    assert res.summary["status"] == "completed" and res.summary["steps"] == 3
    assert plug.configured == {"kick_m_s": 10.0}
    assert plug.step_ends == 3 and plug.calls_seen == 3
    summary = json.loads((res.out_dir / "summary.json").read_text())
    assert summary["count_calls"] == 3
    # the last call's kick is the last thing that touched the velocity
    assert summary["vx_mean"] > 9.0
    assert not (res.out_dir / "frames").exists()


def test_plugin_step_parameters_are_validated(tmp_path):
    with pytest.raises(CaseError) as info:
        sphframe.prepare(str(STILL), {"scheme.steps": STEPS + ["count_calls"],
                                      "steps.count_calls.kick": 1.0},
                         plugins=[CountingPlugin()])
    assert info.value.key == "steps.count_calls.kick"
    assert "did you mean 'kick_m_s'" in str(info.value)


def test_plugin_step_unknown_without_the_plugin():
    with pytest.raises(CaseError) as info:
        sphframe.prepare(str(STILL), {"scheme.steps": STEPS + ["count_calls"]})
    assert info.value.key == "scheme.steps[8]"


# ------------------------------------------------------------------ bad plugins
class MisspeltRegister:
    @hookimpl
    def sphframe_register_operator(self, registry):       # no "s"
        registry.add("never", CountCalls)


class MisspeltStepEnd:
    @hookimpl
    def sphframe_step_ends(self, sim):
        pass


@pytest.mark.parametrize("plugin, bad, good", [
    (MisspeltRegister(), "sphframe_register_operator", "sphframe_register_operators"),
    (MisspeltStepEnd(), "sphframe_step_ends", "sphframe_step_end"),
])
def test_misspelt_hook_fails_at_load(plugin, bad, good, tmp_path):
    with pytest.raises(PluginError) as info:
        sphframe.run(str(STILL), plugins=[plugin], **tiny(tmp_path))
    msg = str(info.value)
    assert f"unknown hook '{bad}'" in msg and f"did you mean '{good}'" in msg
    assert type(plugin).__name__ in msg
    assert not (tmp_path / "out").exists(), "nothing may run or be written"


def test_hook_with_arguments_the_spec_lacks():
    @hookimpl
    def sphframe_step_end(sim, step):
        pass

    mod = types.ModuleType("argplugin")
    mod.sphframe_step_end = sphframe_step_end
    msg = refusal(mod)
    assert "argplugin" in msg and "step" in msg


def test_unmarked_hook_function_is_refused():
    class Unmarked:
        def sphframe_register_operators(self, registry):
            registry.add("never", CountCalls)

    assert "not marked @sphframe.hookimpl" in refusal(Unmarked())


def test_same_name_twice_names_both_plugins():
    msg = refusal(registering("operators", "xsph", CountCalls, "Duplicate"))
    assert "'xsph' registered twice" in msg
    assert "'isph'" in msg and "'Duplicate'" in msg


def test_two_plugins_registering_one_name(tmp_path):
    msg = refusal(registering("writers", "csv", sphframe.Writer, "first_csv"),
                  registering("writers", "csv", sphframe.Writer, "second_csv"),
                  entry_points=False)
    assert "'first_csv'" in msg and "'second_csv'" in msg


class BadParams(Operator):
    params = {"x": 1.0}


@pytest.mark.parametrize("kind, name, obj, needle", [
    ("operators", "thing", object, "subclass of sphframe.Operator"),
    ("boundaries", "thing", CountCalls, "subclass of sphframe.Boundary"),
    ("cases", "thing", 42, "path to a TOML case file"),
    ("operators", "bad_params", BadParams, "'x' must be a sphframe.Param"),
    ("operators", "my.step", CountCalls, "not a plain key"),
], ids=["not_an_operator", "not_a_boundary", "not_a_case_file", "bad_parameter_declaration",
        "name_not_a_case_key"])
def test_registering_a_wrong_object_names_the_plugin(kind, name, obj, needle):
    msg = refusal(registering(kind, name, obj, "Wrong"))
    assert needle in msg and "'Wrong'" in msg


def test_plugin_crashing_while_registering():
    class Crash:
        @hookimpl
        def sphframe_register_rheology(self, registry):
            raise RuntimeError("boom")

    msg = refusal(Crash())
    assert "Crash" in msg and "boom" in msg


def test_same_plugin_object_twice():
    import sphframe_isph
    with pytest.raises(PluginError, match="loaded twice"):
        Plugins(extra=[sphframe_isph])


# ------------------------------------------------------------------ disabling plugins
def test_disable_walls_makes_tank_unavailable(monkeypatch):
    monkeypatch.setenv("SPHFRAME_DISABLE_PLUGINS", "walls")
    pl = Plugins()
    assert "tank" not in pl.boundaries
    assert "xsph" in pl.operators
    with pytest.raises(CaseError) as info:
        sphframe.prepare(str(STILL))
    assert info.value.key == "boundaries.tank"
    assert "SPHFRAME_DISABLE_PLUGINS" in str(info.value)


def test_disable_walls_cli_exit_2(tmp_path):
    res = subprocess.run([sys.executable, "-m", "sphframe.cli", "run", str(STILL)], cwd=tmp_path,
                         env=cli_env(SPHFRAME_DISABLE_PLUGINS="walls"), capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert "boundaries.tank" in res.stderr and "still_tank_paper.toml" in res.stderr


def test_disable_misspelt_plugin_name(monkeypatch):
    monkeypatch.setenv("SPHFRAME_DISABLE_PLUGINS", "wals")
    with pytest.raises(PluginError, match="did you mean 'walls'"):
        Plugins()


# ------------------------------------------------------------------ through the CLI
def _fake_distribution(root: Path, module_source: str) -> dict:
    """A plugin distribution on PYTHONPATH with entry point ``broken`` in group sphframe."""
    (root / "broken_plugin.py").write_text(textwrap.dedent(module_source))
    info = root / "broken_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[sphframe]\nbroken = broken_plugin\n")
    path = os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")]))
    return cli_env(PYTHONPATH=path)


@pytest.mark.parametrize("source, needles", [
    ("""
     from sphframe import hookimpl
     @hookimpl
     def sphframe_step_ends(sim):
         pass
     """, ("plugin error", "'broken'", "sphframe_step_ends", "did you mean 'sphframe_step_end'")),
    ("import no_such_module_here\n",
     ("plugin error", "'broken'", "does not load", "SPHFRAME_DISABLE_PLUGINS=broken")),
])
def test_cli_bad_entry_point_plugin(tmp_path, source, needles):
    env = _fake_distribution(tmp_path, source)
    res = subprocess.run([sys.executable, "-m", "sphframe.cli", "run", str(STILL)], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    for n in needles:
        assert n in res.stderr, res.stderr
    # and disabling it by name gets past it (to the listing, which needs no case)
    env["SPHFRAME_DISABLE_PLUGINS"] = "broken"
    ok = subprocess.run([sys.executable, "-m", "sphframe.cli", "cases"], cwd=tmp_path, env=env,
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert "still_tank" in ok.stdout


# ------------------------------------------------------------------ the pipeline's fields
def test_scheduler_rejects_a_field_read_before_it_is_written():
    steps = [s for s in STEPS if s != "xsph"]
    with pytest.raises(CaseError) as info:
        sphframe.prepare(str(STILL), {"scheme.steps": steps, "steps.xsph": None})
    assert info.value.key == "scheme.steps"
    assert "move_final" in str(info.value) and "velocity_xsph" in str(info.value)
    assert "still_tank_paper.toml" in str(info.value)


def test_scheduler_names_the_step_that_must_come_earlier():
    steps = [s for s in STEPS if s != "xsph"]
    steps.insert(steps.index("move_final") + 1, "xsph")
    with pytest.raises(CaseError) as info:
        sphframe.prepare(str(STILL), {"scheme.steps": steps})
    assert info.value.key == "scheme.steps"
    assert "written by 'xsph', which must come earlier" in str(info.value)
