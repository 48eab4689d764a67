"""The command samples in README.md and docs/user-guide.md are the program's: every one is run.

In ```console blocks a line starting with ``$ `` is a command and the lines after it are its
output (stdout and stderr together); ``...`` in a line matches any text, and a line that is
only ``...`` matches any number of lines. In ```bash blocks every line is a command. A
``sphframe`` command with output shown is run and its output compared; one without is
checked as far as it can be without running it: ``sphframe run`` as ``sphframe check`` (the
case, every override and the output folder are valid, ``--overwrite`` included), anything else by the argument parser.
``echo $?`` shows the exit code of the command before it. Other programs (pip, pytest, cp) are
not run. The commands of a page run in order in one scratch folder that holds the
repository's ``cases/`` and ``tests/`` folders.
"""

from __future__ import annotations

import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

from sphframe import cli

ROOT = Path(__file__).resolve().parents[1]
PAGES = ["README.md", "docs/user-guide.md"]


def commands(page: str) -> list[tuple[int, list[str], list[str] | None]]:
    """(line number, argv, expected output or None) of every command on ``page``."""
    out = []
    lines = (ROOT / page).read_text().splitlines()
    k = 0
    while k < len(lines):
        m = re.match(r"^```(console|bash)\s*$", lines[k])
        k += 1
        if not m:
            continue
        block = []
        while k < len(lines) and not lines[k].startswith("```"):
            block.append((k + 1, lines[k]))
            k += 1
        k += 1
        console = m.group(1) == "console"
        j = 0
        while j < len(block):
            no, text = block[j]
            j += 1
            if console and not text.startswith("$ "):
                raise AssertionError(f"{page}:{no}: output before any command: {text!r}")
            text = text[2:] if console else text
            while text.rstrip().endswith("\\") and j < len(block):
                text = text.rstrip()[:-1] + " " + block[j][1].strip()
                j += 1
            expected = None
            if console:
                expected = []
                while j < len(block) and not block[j][1].startswith("$ "):
                    expected.append(block[j][1])
                    j += 1
            argv = shlex.split(text, comments=True)
            if argv:
                out.append((no, argv, expected if expected else None))
    return out


def matches(expected: list[str], actual: list[str]) -> bool:
    pattern = "".join(r"(?:.*\n)*?" if e.strip() == "..." else
                        ".*".join(re.escape(part) for part in e.split("...")) + r"\n"
                        for e in expected)
    return re.fullmatch(pattern, "".join(a + "\n" for a in actual)) is not None


def run_cli(argv: list[str]) -> tuple[int, list[str]]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        try:
            rc = cli.main(argv)
        except SystemExit as e:       # argparse: --help, --version, usage errors
            rc = e.code if isinstance(e.code, int) else 2
    # numba's compile notice depends on what this process compiled before, not on the page
    return rc, [s for s in buf.getvalue().splitlines()
                if not s.startswith(("sphframe: compiling numba", "sphframe: compiled "))]


@pytest.mark.parametrize("page", PAGES)
def test_every_command_sample_is_what_the_program_does(page, tmp_path, monkeypatch):
    for name in ("cases", "tests"):
        (tmp_path / name).symlink_to(ROOT / name)
    monkeypatch.chdir(tmp_path)
    found = commands(page)
    assert found, f"{page}: no command samples found"
    last_rc, checked = None, 0
    for no, argv, expected in found:
        where = f"{page}:{no}: {shlex.join(argv)}"
        if argv[:2] == ["echo", "$?"]:
            assert expected == [str(last_rc)], f"{where}: the exit code was {last_rc}"
            continue
        if argv[0] != "sphframe":
            continue
        args = argv[1:]
        if expected is None and args and args[0] == "run" and "--resume" not in args:
            # not run: validated as `sphframe check` would (case, overrides, output folder)
            args = ["check"] + args[1:]
        elif expected is None:
            ns = cli.build_parser().parse_args(args)
            assert ns.func, where
            checked += 1
            continue
        rc, lines = run_cli(args)
        last_rc = rc
        if expected is None:
            assert rc == 0, f"{where}: exit {rc}: {lines}"
        else:
            assert matches(expected, lines), (f"{where}: the documented output\n"
                                              + "\n".join(expected) + "\nis not what it "
                                              "prints:\n" + "\n".join(lines))
        checked += 1
    assert checked >= 3, page


def test_the_matcher_can_fail():
    assert matches(["a ... c"], ["a b c"])
    assert matches(["x", "...", "y"], ["x", "1", "2", "y"])
    assert not matches(["a ... c"], ["a b d"])
    assert not matches(["x", "y"], ["x", "z", "y"])
