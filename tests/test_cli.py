"""The command line (``sphframe cases | plugins | run``) and the layered configuration:
defaults <- case file <- overrides, and the resolved case written back as TOML."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import sphframe
from sphframe import Plugins
from sphframe.case import read_toml, resolve, to_toml

ROOT = Path(__file__).resolve().parents[1]
STILL = ROOT / "cases" / "still_tank.toml"
CONSOLE_SCRIPT = Path(sys.executable).parent / "sphframe"


def cli_env() -> dict:
    return {k: v for k, v in os.environ.items() if k != "SPHFRAME_DISABLE_PLUGINS"}


def run_cli(*args, cwd=None, script=False, timeout=300):
    cmd = [str(CONSOLE_SCRIPT)] if script else [sys.executable, "-m", "sphframe.cli"]
    return subprocess.run([*cmd, *args], cwd=cwd, env=cli_env(), capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(autouse=True)
def _no_disabled_plugins(monkeypatch):
    monkeypatch.delenv("SPHFRAME_DISABLE_PLUGINS", raising=False)


# ------------------------------------------------------------------ listings and help
def test_the_console_script_is_installed():
    # the README's install command puts `sphframe` next to the interpreter; the listing test
    # below runs it, so a missing script must fail here rather than skip there
    assert CONSOLE_SCRIPT.is_file(), f"no console script at {CONSOLE_SCRIPT}"


def test_cases_lists_bundled_cases_with_description():
    res = run_cli("cases", script=True)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    by_name = {ln.split(None, 1)[0]: ln.split(None, 1)[1] for ln in lines}
    assert len(lines) == len(by_name)
    for path in sorted((ROOT / "cases").glob("*.toml")):
        desc = tomllib.loads(path.read_text())["case"]["description"]
        assert by_name[path.stem] == desc


def test_plugins_lists_what_each_plugin_registers(capsys):
    from sphframe.cli import main
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    rows = [ln.split(None, 3) for ln in out.strip().splitlines()]
    got = {(r[0], r[1], r[2]) for r in rows}
    for name in ("body_force", "viscosity", "move_intermediate", "continuity",
                 "pressure_explicit", "pressure_correction", "xsph", "move_final"):
        assert ("isph", "operators", name) in got
    assert ("rheology", "rheology", "newtonian") in got
    assert ("walls", "boundaries", "tank") in got
    assert ("vtu", "writers", "vtu") in got
    assert ("cases", "cases", "still_tank") in got
    assert all(len(r) == 4 and r[3] for r in rows), "every entry has a description"


def test_plugins_lists_other_hooks_too():
    class Hooks:
        @sphframe.hookimpl
        def sphframe_step_end(self, sim):
            pass

    rows = Plugins(extra=[Hooks()]).describe()
    assert ("Hooks", "hook", "sphframe_step_end", "") in rows


def test_run_help():
    res = run_cli("run", "--help")
    assert res.returncode == 0
    for flag in ("--set", "--dx", "--tf", "--dt", "--out", "--threads", "KEY=VALUE"):
        assert flag in res.stdout


def test_no_command_is_a_usage_error():
    res = run_cli()
    assert res.returncode == 2 and "usage:" in res.stderr and "Traceback" not in res.stderr


# ------------------------------------------------------------------ layered configuration
def test_resolved_case_round_trips_through_toml(tmp_path):
    sim = sphframe.prepare(str(STILL), {"output.interval_s": 0.02, "steps.xsph.epsilon": 0.25})
    text = to_toml(sim.case)
    parsed = tomllib.loads(text)                      # valid TOML
    assert parsed == sim.case
    path = tmp_path / "case.toml"
    path.write_text(text)
    assert resolve(read_toml(path), sim.plugins, str(path)) == sim.case
    again = sphframe.prepare(str(path))
    assert again.case == sim.case
    assert again.particles.n == sim.particles.n


def test_defaults_are_filled_in():
    case = sphframe.prepare(str(STILL)).case
    assert case["run"]["max_steps"] == 0
    assert case["particles"]["reorder_every"] == 25
    assert case["steps"]["shifting"]["A"] == 2.0               # the plugin's own default
    assert case["scheme"]["pressure_gradient"] == "projection"    # a value two steps share
    assert case["boundaries"]["tank"]["wall_pressure"] == "static"          # the scheme's
    assert case["boundaries"]["tank"]["origin_m"] == [0.0, 0.0]
    assert case["scheme"]["name"] == "default"
    assert case["time"]["step"] == "adaptive"
    assert case["output"]["dir"] == str(Path("results") / "still_tank")


def test_dotted_overrides_change_values():
    case = sphframe.prepare("still_tank", {"output.interval_s": 0.02, "steps.xsph.epsilon": 0.3,
                                           "boundaries.tank.layers": 4, "tf": 0.5,
                                           "fluid.blocks[0].hi_m": [1.0, 0.4]}).case
    assert case["output"]["interval_s"] == 0.02
    assert case["steps"]["xsph"]["epsilon"] == 0.3
    assert case["boundaries"]["tank"]["layers"] == 4
    assert case["time"]["end_s"] == 0.5
    assert case["fluid"]["blocks"][0]["hi_m"] == [1.0, 0.4]


def test_set_parses_values_like_toml(monkeypatch):
    from sphframe.cli import _overrides, build_parser
    args = build_parser().parse_args(["run", "x.toml", "--dx", "0.05", "--set", "time.end_s=0.1",
                                      "--set", 'output.writers=["vtu"]', "--set", "case.name=a=b",
                                      "--set", "output.progress=false"])
    assert _overrides(args) == {"particles.dx_m": 0.05, "time.end_s": 0.1,
                                "output.writers": ["vtu"], "case.name": "a=b",
                                "output.progress": False}


def test_dx_changes_the_particle_count():
    coarse = sphframe.prepare(str(STILL), {"dx": 0.05})
    fine = sphframe.prepare(str(STILL), {"dx": 0.025})
    assert coarse.particles.n_fluid == 20 * 10
    assert fine.particles.n_fluid == 4 * coarse.particles.n_fluid
    assert fine.case["particles"]["dx_m"] == 0.025


# ------------------------------------------------------------------ a tiny real run
def test_cli_run_writes_the_resolved_case(tmp_path):
    out = tmp_path / "out"
    res = run_cli("run", "still_tank", "--dx", "0.05", "--out", str(out), "--set",
                  "run.max_steps=2", "--set", "output.writers=[]", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    written = tomllib.loads((out / "case.toml").read_text())
    assert written["particles"]["dx_m"] == 0.05
    assert written["run"]["max_steps"] == 2
    assert written["output"]["dir"] == str(out)
    # re-running from it resolves to the same case
    assert sphframe.prepare(str(out / "case.toml")).case == written
    assert (out / "summary.json").exists() and (out / "run.log").exists()
