"""Bad input gets one clear message on stderr (file, key, value, what is allowed), exit code 2
and no traceback.

Every failure mode runs the real CLI (``python -m sphframe.cli run ...``) in a subprocess on a
small case file written to a temporary folder (cases/still_tank_paper.toml, modified) or with
``--set`` / ``--dx`` overrides. All errors are raised while the case is loaded and set up,
before the first step, so no simulation runs. The subprocesses are started together (a
module fixture) and each test checks its own result.
"""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import pytest

import sphframe
from sphframe.case import apply_overrides, parse_value, split_key

ROOT = Path(__file__).resolve().parents[1]
# the paper's still tank with its scheme's step list written out, for the errors in step lists
STEPS = ('steps = ["body_force", "viscosity", "move_intermediate", "continuity",\n'
         '         "pressure_explicit", "pressure_correction", "xsph", "move_final"]')
STILL = (ROOT / "cases" / "still_tank_paper.toml").read_text().replace(
    '[scheme]\nname = "paper"\n', '[scheme]\nname = "paper"\n' + STEPS + "\n")
DAM = (ROOT / "cases" / "dam_break.toml").read_text()


def cli_env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "SPHFRAME_DISABLE_PLUGINS"}
    env.update(extra)
    return env


def run_cli(args, cwd, env=None, timeout=180) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sphframe.cli", *args], cwd=cwd, env=env or cli_env(),
                          capture_output=True, text=True, timeout=timeout)


def edit(old: str, new: str, base: str = STILL) -> Callable[[], str]:
    """A case text: ``base`` with ``old`` replaced (which must occur in it)."""
    def make():
        assert old in base, old
        return base.replace(old, new)
    return make


@dataclass
class Bad:
    """One failure mode: the case file text (None: no file), the CLI arguments after
    ``run`` (``{case}`` is the case file), and what stderr must contain."""

    id: str
    text: Callable[[], str] | None
    args: tuple = ("{case}",)
    needles: tuple = ()
    env: dict = field(default_factory=dict)
    names_file: bool = True
    sub: bool = False   #: run in a subprocess (else through sphframe.cli.main in-process)


BAD = [
    # ---- files
    Bad("missing_file", None, ("missing_case.toml",), ("missing_case.toml", "no such case file")),
    Bad("missing_folder", None, ("no/such/folder/case.toml",),
        ("no/such/folder/case.toml", "no such case file", "does not exist")),
    Bad("unknown_bundled_name", None, ("still_tnk",),
        ("still_tnk", "did you mean 'still_tank'", "dam_break")),
    Bad("folder_not_file", None, (".",), ("is a folder",)),
    Bad("toml_syntax", lambda: STILL.replace("[time]", "[time", 1), needles=("TOML syntax error",)),
    Bad("toml_syntax_value", edit("end_s = 2.0", "end_s = 2.0.0"), needles=("TOML syntax error",)),
    # ---- unknown names, with "did you mean"
    Bad("unknown_key", edit("dx_m = 0.02", "dxm = 0.02"),
        needles=("particles.dxm", "did you mean 'dx_m'", "allowed keys")),
    Bad("unknown_key_step_table", edit("epsilon = 0.5", "epsilonn = 0.5"),
        needles=("steps.xsph.epsilonn", "did you mean 'epsilon'")),
    Bad("unknown_key_boundary", edit("layers = 3", "layer = 3"),
        needles=("boundaries.tank.layer", "did you mean 'layers'")),
    Bad("unknown_key_rheology", edit("mu_Pa_s = 1.0e-3", "mu_pa_s = 1.0e-3"),
        needles=("rheology.mu_pa_s", "did you mean 'mu_Pa_s'")),
    Bad("unknown_key_block", edit("hi_m = [1.0, 0.5]", "high_m = [1.0, 0.5]"),
        needles=("fluid.blocks[0].high_m", "did you mean 'hi_m'")),
    Bad("unknown_section", edit("[time]", "[tme]"), needles=("'tme'", "did you mean 'time'")),
    Bad("unknown_step", edit('"xsph"', '"xsp"'),
        needles=("scheme.steps[6]", "'xsp'", "did you mean 'xsph'")),
    Bad("unknown_rheology_law", edit('law = "newtonian"', 'law = "newtonain"'),
        needles=("rheology.law", "'newtonain'", "did you mean 'newtonian'")),
    Bad("unknown_boundary_type", edit("[boundaries.tank]", "[boundaries.tnk]"),
        needles=("boundaries.tnk", "unknown boundary type", "did you mean 'tank'")),
    Bad("unknown_writer", edit('writers = ["vtu"]', 'writers = ["vtk"]'),
        needles=("output.writers[0]", "'vtk'", "did you mean 'vtu'")),
    Bad("unknown_kernel", edit('kernel = "cubic_spline"', 'kernel = "cubic_spine"'),
        needles=("particles.kernel", "did you mean 'cubic_spline'")),
    Bad("step_table_not_in_pipeline",
        edit(STEPS, 'steps = ["body_force", "viscosity", "move_intermediate", "continuity", '
                    '"pressure_correction", "xsph", "move_final"]'),
        needles=("steps.pressure_explicit", "not listed in scheme.steps")),
    Bad("writer_listed_twice", edit('writers = ["vtu"]', 'writers = ["vtu", "vtu"]'),
        needles=("output.writers[1]", "twice")),
    # ---- wrong types
    Bad("wrong_type_string", edit("dx_m = 0.02", 'dx_m = "0.02"'),
        needles=("particles.dx_m", "'0.02'", "wrong type", "a number")),
    Bad("wrong_type_int", edit("layers = 3", "layers = 2.5"),
        needles=("boundaries.tank.layers", "2.5", "an integer")),
    Bad("wrong_type_list", edit("size_m = [1.0, 0.8]", "size_m = 1.0"),
        needles=("boundaries.tank.size_m", "a list")),
    Bad("wrong_length", edit("size_m = [1.0, 0.8]", "size_m = [1.0, 0.8, 0.5]"),
        needles=("boundaries.tank.size_m", "expected 2")),
    Bad("section_not_table", lambda: "time = 3\n" + STILL.replace("[time]\nend_s = 2.0\n"
                                                                    'step = "fixed"\n'
                                                                    "dt_s = 5.0e-4\n", ""),
        needles=("'time'", "a table")),
    Bad("missing_rheology", edit('[rheology]\nlaw = "newtonian"\nmu_Pa_s = 1.0e-3\n', ""),
        needles=("rheology.law", "viscosity")),
    Bad("missing_required", edit("blocks = [{ lo_m = [0.0, 0.0], hi_m = [1.0, 0.5] }]", ""),
        needles=("fluid.blocks", "missing")),
    # ---- out of range
    Bad("dx_negative", edit("dx_m = 0.02", "dx_m = -0.02"),
        needles=("particles.dx_m", "-0.02", "> 0")),
    Bad("dx_zero", None, ("{case}", "--dx", "0"), ("particles.dx_m", "0.0", "> 0")),
    Bad("end_time_negative", edit("end_s = 2.0", "end_s = -1.0"),
        needles=("time.end_s", "-1.0", ">= 0")),
    Bad("end_time_negative_set", None, ("{case}", "--set", "time.end_s=-0.5"),
        ("time.end_s", "-0.5", ">= 0")),
    Bad("not_finite", None, ("{case}", "--set", "time.dt_s=inf"), ("time.dt_s", "finite")),
    Bad("block_inverted", edit("hi_m = [1.0, 0.5]", "hi_m = [1.0, -0.5]"),
        needles=("fluid.blocks[0].hi_m", "must exceed")),
    Bad("water_outside_tank_hi", edit("hi_m = [1.0, 0.5]", "hi_m = [1.5, 0.5]"),
        needles=("fluid.blocks[0].hi_m", "[1.5, 0.5]", "inside the tank")),
    Bad("water_outside_tank_lo", edit("lo_m = [0.0, 0.0]", "lo_m = [-0.2, 0.0]"),
        needles=("fluid.blocks[0].lo_m", "[-0.2, 0.0]", "inside the tank")),
    Bad("water_outside_tank_set", None, ("{case}", "--set", "fluid.blocks[0].hi_m=[1.0, 0.9]"),
        ("fluid.blocks[0].hi_m", "[1.0, 0.9]", "inside the tank")),
    Bad("too_many_threads", None, ("{case}", "--threads", "100000"), ("run.threads", "100000")),
    # ---- would not fit in memory
    Bad("memory_dam_break_dx", lambda: DAM, ("{case}", "--dx", "1e-5"),
        ("particles.dx_m", "1e-05", "GiB", "use a larger dx_m")),
    Bad("memory_absurd_dx", None, ("{case}", "--dx", "1e-300"), ("particles.dx_m", "1e-300")),
    # the fluid alone fits in 0.0021 GiB, fluid + walls does not: the scheduler's check
    Bad("memory_with_walls", None, ("{case}", "--set", "run.memory_limit_gib=0.0021"),
        ("particles.dx_m", "GiB")),
    # ---- overrides
    Bad("set_without_equals", None, ("{case}", "--set", "time.dt_s"),
        ("--set", "time.dt_s", "KEY=VALUE"), names_file=False),
    Bad("set_empty_key", None, ("{case}", "--set", "=3"), ("--set", "KEY=VALUE"),
        names_file=False),
    Bad("set_wrong_type", None, ("{case}", "--set", "time.dt_s=abc"),
        ("time.dt_s", "'abc'", "wrong type", "a number")),
    Bad("set_unknown_key", None, ("{case}", "--set", "particles.dxx_m=0.01"),
        ("particles.dxx_m", "did you mean 'dx_m'")),
    Bad("set_unknown_section", None, ("{case}", "--set", "tme.end_s=1"),
        ("tme.end_s", "did you mean 'time'")),
    Bad("set_malformed_key", None, ("{case}", "--set", "time..end_s=1"),
        ("time..end_s", "malformed")),
    Bad("set_bad_index", None, ("{case}", "--set", "fluid.blocks[3].hi_m=[1.0, 0.5]"),
        ("fluid.blocks[3].hi_m", "out of range")),
    Bad("set_wrong_bool", None, ("{case}", "--set", "output.progress=yes"),
        ("output.progress", "'yes'", "true/false")),
    Bad("set_unknown_writer", None, ("{case}", "--set", 'output.writers=["vtk"]'),
        ("output.writers[0]", "did you mean 'vtu'")),
    Bad("set_step_table_unused", None,
        ("{case}", "--set", 'scheme.steps=["body_force", "viscosity", "move_intermediate", '
                            '"continuity", "pressure_explicit", "pressure_correction", '
                            '"move_final"]'),
        ("steps.xsph", "not listed in scheme.steps")),
    # ---- pipeline (checked by the scheduler before particles are stepped)
    Bad("pipeline_reads_unwritten_field",
        lambda: edit(STEPS, 'steps = ["body_force", "viscosity", "move_intermediate", '
                            '"continuity", "pressure_explicit", "pressure_correction", '
                            '"move_final"]')().replace("[steps.xsph]\nepsilon = 0.5\n", ""),
        needles=("scheme.steps", "move_final", "velocity_xsph")),
    # ---- output folder
    Bad("output_dir_unwritable", None, ("{case}", "--out", "a_file/results"), ("output.dir",)),
]

#: The failure modes the issue names run through a real subprocess (exit code and stderr of
#: the process); the others through ``sphframe.cli.main`` in this process (the same code
#: path without the interpreter start-up).
SUBPROCESS = {
    "missing_file", "missing_folder", "unknown_bundled_name", "toml_syntax", "unknown_key",
    "unknown_key_step_table", "unknown_section", "wrong_type_string", "dx_negative", "dx_zero",
    "water_outside_tank_hi", "end_time_negative", "memory_dam_break_dx", "memory_with_walls",
    "set_without_equals", "set_wrong_type", "set_unknown_key", "unknown_step",
    "unknown_rheology_law", "unknown_boundary_type", "unknown_writer",
    "step_table_not_in_pipeline", "pipeline_reads_unwritten_field",
}
for _b in BAD:
    _b.sub = _b.id in SUBPROCESS
assert SUBPROCESS <= {b.id for b in BAD}


def _setup(bad: Bad, d: Path) -> tuple[str, list[str]]:
    d.mkdir(parents=True, exist_ok=True)
    (d / "a_file").write_text("not a folder\n")
    name = f"{bad.id}.toml"
    (d / name).write_text(bad.text() if bad.text else STILL)
    return name, ["run", *(a.replace("{case}", name) for a in bad.args)]


@pytest.fixture(scope="module")
def sub_results(tmp_path_factory):
    """Run the subprocess failure modes, several at a time."""
    root = tmp_path_factory.mktemp("case_errors")
    jobs = {}
    with ThreadPoolExecutor(max_workers=max(2, min(8, 2 * (os.cpu_count() or 1)))) as pool:
        for bad in BAD:
            if bad.sub:
                name, args = _setup(bad, root / bad.id)
                jobs[bad.id] = (pool.submit(run_cli, args, root / bad.id, cli_env(**bad.env)),
                                name, args)
        return {k: (f.result().returncode, f.result().stdout, f.result().stderr, name, args)
                for k, (f, name, args) in jobs.items()}


def _in_process(bad: Bad, d: Path, monkeypatch, capsys):
    from sphframe.cli import main
    name, args = _setup(bad, d)
    monkeypatch.chdir(d)
    monkeypatch.delenv("SPHFRAME_DISABLE_PLUGINS", raising=False)
    for k, v in bad.env.items():
        monkeypatch.setenv(k, v)
    rc = main(args)
    out = capsys.readouterr()
    return rc, out.out, out.err, name, args


@pytest.mark.parametrize("bad", BAD, ids=[f"{b.id}{'-subprocess' if b.sub else ''}" for b in BAD])
def test_bad_input_exits_2_with_one_clear_message(bad, request, tmp_path, monkeypatch, capsys):
    if bad.sub:
        rc, out, err, name, args = request.getfixturevalue("sub_results")[bad.id]
    else:
        rc, out, err, name, args = _in_process(bad, tmp_path / bad.id, monkeypatch, capsys)
    shown = f"args {args}:\nstdout: {out}\nstderr: {err}"
    assert rc == 2, shown
    assert "Traceback" not in err, shown
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one message line; {shown}"
    assert lines[0].startswith("sphframe: "), shown
    if bad.names_file and "{case}" in bad.args:
        assert name in err, f"the message does not name the file; {shown}"
    for needle in bad.needles:
        assert needle in err, f"{needle!r} missing; {shown}"
    assert out == "", shown


def test_error_names_the_override_that_set_the_value(sub_results):
    err = sub_results["set_wrong_type"][2]
    assert "set by the override time.dt_s" in err


def test_python_api_raises_case_error(tmp_path):
    with pytest.raises(sphframe.CaseError) as info:
        sphframe.run(tmp_path / "nonexistent.toml")
    assert "nonexistent.toml" in str(info.value)
    assert "no such case file" in str(info.value)
    res = subprocess.run([sys.executable, "-c", "import sphframe; sphframe.run('nonexistent.toml')"],
                         cwd=tmp_path, env=cli_env(), capture_output=True, text=True, timeout=120)
    assert res.returncode == 1
    assert "sphframe.errors.CaseError: nonexistent.toml: no such case file" in res.stderr


def test_python_api_raises_case_error_for_bad_values():
    with pytest.raises(sphframe.CaseError) as info:
        sphframe.prepare("still_tank", {"dx": -1.0})
    assert info.value.key == "particles.dx_m"
    with pytest.raises(sphframe.CaseError) as info:
        sphframe.prepare({"time": {"end_s": 1.0}}, {})
    assert info.value.key == "fluid.blocks" and info.value.source == "<dict>"
    with pytest.raises(sphframe.CaseError):
        sphframe.prepare(42)


# ------------------------------------------------------------------ overrides, in-process
def test_parse_value_uses_toml_syntax_else_string():
    assert parse_value("0.02") == 0.02
    assert parse_value("3") == 3
    assert parse_value("true") is True
    assert parse_value('["a", "b"]') == ["a", "b"]
    assert parse_value("abc") == "abc"
    assert parse_value("") == ""


def test_split_key_and_indexed_overrides():
    assert split_key("fluid.blocks[0].hi_m") == ["fluid", "blocks", 0, "hi_m"]
    raw = {"fluid": {"blocks": [{"lo_m": [0.0, 0.0], "hi_m": [1.0, 0.5]}]},
           "physics": {"gravity_m_s2": [0.0, -9.81]}}
    out = apply_overrides(raw, {"fluid.blocks[0].hi_m": [0.5, 0.25],
                                "physics.gravity_m_s2[1]": -1.0, "time.end_s": 0.1}, "x.toml")
    assert out["fluid"]["blocks"][0]["hi_m"] == [0.5, 0.25]
    assert out["physics"]["gravity_m_s2"] == [0.0, -1.0]
    assert out["time"] == {"end_s": 0.1}
    assert raw["fluid"]["blocks"][0]["hi_m"] == [1.0, 0.5], "the input must not change"
    for key, needle in (("fluid.blocks[1].lo_m", "out of range"), ("time.end_s.x", "not a table"),
                        ("a..b", "malformed"), ("fluid.blocks.x", "not a table")):
        with pytest.raises(sphframe.CaseError) as info:
            apply_overrides({"time": {"end_s": 1.0}, **raw}, {key: 1}, "x.toml")
        assert needle in str(info.value) and info.value.key == key
