"""What a new user meets first (issue #29): output folders and refused cases, `sphframe
check`, the tests on a machine with plugins of its own, and docs that say what the code does."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import meshio
import pytest

import sphframe
from sphframe import cli
from sphframe.plugins import Plugins, installed_entry_points
from sphframe.recorder import STATUSES

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "user-guide.md"


def _cli(capsys, *argv) -> tuple[int, str]:
    rc = cli.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out + out.err


def _section(text: str, heading: str) -> str:
    """The text under a markdown heading, to the next heading of the same or a higher level
    (a ``#`` line inside a fenced block is no heading)."""
    lines, fenced, level, out = text.splitlines(), False, None, []
    for line in lines:
        if line.startswith("```"):
            fenced = not fenced
        m = None if fenced else re.match(r"^(#+) (.*?)\s*$", line)
        if level is None:
            if m and m.group(2) == heading:
                level = len(m.group(1))
            continue
        if m and len(m.group(1)) <= level:
            break
        out.append(line)
    assert level is not None, f"no heading {heading!r}"
    return "\n".join(out) + "\n"


def _prose(text: str) -> str:
    """``text`` without its fenced blocks (command samples are checked by running them)."""
    return re.sub(r"^```.*?^```", "", text, flags=re.M | re.S)


# ------------------------------------------------------------------ output folders
def test_a_refused_case_leaves_no_folder_and_check_names_a_folder_in_use(tmp_path, capsys):
    out = tmp_path / "r"
    quick = ["--dx", "0.05", "--tf", "0.01", "--out", str(out), "--set", "output.progress=false"]
    # water outside the tank: refused once the boundaries are known, after the folder checks
    rc, text = _cli(capsys, "run", "still_tank", *quick, "--set", "fluid.blocks[0].hi_m=[2.0, 0.5]")
    assert rc == 2 and "outside the boundaries' interior" in text, text
    assert not out.exists(), "a refused case claimed its output folder"
    rc, text = _cli(capsys, "run", "still_tank", *quick)      # the corrected run goes there
    assert rc == 0, text
    # the folder now holds a run: `check` says what `run` would say, with the choices
    rc, text = _cli(capsys, "check", "still_tank", *quick)
    assert rc == 2, text
    assert "`sphframe run` would refuse its output folder" in text
    assert "holds an earlier run" in text and "--overwrite" in text and "--out" in text
    rc, text = _cli(capsys, "check", "still_tank", *quick, "--overwrite")
    assert rc == 0 and "valid" in text and "an earlier run there is replaced" in text, text
    assert (out / "summary.json").is_file()          # check wrote and cleared nothing


# ------------------------------------------------------------------ the tests themselves
def test_the_tests_see_the_bundled_plugins_only():
    """Run by the next test with a plugin package of a user's installed beside sphframe."""
    bundled = {ep.name for ep in installed_entry_points()
               if ep.dist is not None and ep.dist.name == "sphframe"}
    assert set(Plugins().plugin_names()) == bundled
    laws = Plugins().rheology.names()
    assert "casson" not in laws
    with pytest.raises(sphframe.CaseError) as refused:   # a message that lists every law
        sphframe.prepare("still_tank", {"rheology.law": "binghm"})
    assert str(refused.value).endswith(
        "must be one of " + ", ".join(map(repr, sorted(laws))) + ' (set by the override '
        'rheology.law="binghm")'), refused.value


def test_the_suite_passes_with_a_users_plugin_installed(casson_site):
    env = {**os.environ, "PYTHONPATH": str(casson_site)}
    seen = subprocess.run([sys.executable, "-m", "sphframe.cli", "plugins", "casson"], env=env,
                          capture_output=True, text=True, timeout=120)
    assert seen.returncode == 0, seen.stderr        # it is installed and loads outside the tests
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        f"{__file__}::test_the_tests_see_the_bundled_plugins_only"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]


# ------------------------------------------------------------------ docs against the code
def test_no_hand_written_list_of_the_bundled_cases_can_drift():
    names = set(Plugins().cases.names())
    for page in (GUIDE, ROOT / "README.md"):
        for para in re.split(r"\n\s*\n", _prose(page.read_text())):
            named = {n for n in re.findall(r"`([a-z_]+)(?:\.toml)?`", para) if n in names}
            if "bundled case" in para and len(named) >= 2:   # a list: then the whole list
                assert named == names, (f"{page.name}: a list of bundled cases without "
                                        f"{sorted(names - named)}:\n{para.strip()[:300]}")
    first = _section(GUIDE.read_text(), "1. A first run")
    shown = re.search(r"^\$ sphframe cases.*\n((?:(?!\$ ).*\n)+)", first, re.M)
    assert shown, "section 1 shows no `sphframe cases` listing"
    assert {line.split()[0] for line in shown.group(1).splitlines()
            if line.strip() and not line.startswith("`")} == names


def test_the_summary_statuses_are_the_ones_the_code_writes():
    row = next(line for line in GUIDE.read_text().splitlines()
               if line.startswith("| `status`"))
    assert set(re.findall(r'"([a-z]+)"', row)) == set(STATUSES), row


def _frame_fields_table() -> dict[str, str]:
    text = _section(GUIDE.read_text(), "Frame fields")
    return {m.group(1): m.group(2) for m in re.finditer(r"^\| `(\w+)` \|(.*)$", text, re.M)}


@pytest.mark.parametrize("scheme", ["default", "paper", "projection", "ppe"])
def test_every_field_a_frame_holds_is_documented_with_the_step_that_writes_it(
        scheme, tmp_path):
    out = tmp_path / scheme
    sphframe.run("dam_break", dx=0.1, tf=0.002, out=str(out), output__progress=False,
                 **({"dt": 0.001} if scheme == "paper" else {}), scheme__name=scheme)
    fields = set(meshio.read(out / "frames" / "particles_00000.vtu").point_data)
    table = _frame_fields_table()
    assert fields <= set(table), f"{scheme}: undocumented frame fields {fields - set(table)}"
    plugins = Plugins()
    steps = plugins.schemes.get(scheme).steps
    for field in fields:
        writers = {s for s in steps if field in plugins.operators.get(s).writes}
        # "from `step` ... or `other`" up to the next ";" names the steps that write it
        clauses = " ".join(re.findall(r"\bfrom (?:the )?(`[^;|]*)", table[field]))
        named = set(re.findall(r"`(\w+)`", clauses)) & set(plugins.operators.names())
        if field in ("velocity", "pressure", "density", "mass", "kind", "id"):
            continue      # the particles' own, whatever writes them
        assert writers & named, (f"{scheme}: `{field}` is written by {sorted(writers)}, the "
                                 f"table says {table[field]!r}")
        for step in named:
            assert field in plugins.operators.get(step).writes, (field, step)


def test_the_python_section_names_every_function_to_run_and_read_runs():
    python = _section(GUIDE.read_text(), "9. The Python API")
    for name in ("run", "resume", "prepare", "open_run", "sweep"):
        assert f"sphframe.{name}(" in python, f"the Python section does not show {name}"


def test_plugins_name_shows_what_each_scheme_sets_beside_the_default(capsys):
    plugins = Plugins()
    for s in plugins.schemes.entries():
        for kind, tables in (("steps", s.obj.step_params), ("boundaries",
                                                            s.obj.boundary_params)):
            for name, table in tables.items():
                rc, text = _cli(capsys, "plugins", name)
                assert rc == 0, text
                lines = text.splitlines()
                for key, value in table.items():
                    at = next(k for k, line in enumerate(lines)
                              if line.strip().startswith(f"{key} ") and "default" in line)
                    assert f"{s.name} = {value!r}" in lines[at + 1], (name, key, lines[at + 1])
    rc, text = _cli(capsys, "plugins", "tank")
    assert "default 'static'" in text and "schemes set: paper = 'solved'" in text


def test_a_notebook_extra_installs_jupyter_and_the_docs_say_so():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    assert any(re.match(r"(notebook|jupyterlab)\b", d) for d in extras["notebook"])
    assert '.[notebook]"' in (ROOT / "README.md").read_text()
    gauges = _section(GUIDE.read_text(), "`[gauges.<name>]`")
    assert "Jupyter" in gauges and '.[notebook]"' in gauges
