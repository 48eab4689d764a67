"""The user guide's parameter tables give the defaults the code declares: every row whose
default cell is a TOML value is compared with the ``Param`` it documents, so a changed default
cannot leave the guide behind."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from sphframe.case import CORE_SCHEMA
from sphframe.plugins import Plugins

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "user-guide.md"


def _owners(plugins):
    """(line pattern, the params it documents) for the guide's table headings."""
    shared = {}
    for name in plugins.operators.names():
        shared.update(getattr(plugins.operators.get(name), "shared_params", {}))
    out = [(re.compile(rf"^### `\[{sec}\]`"), {**spec, **(shared if sec == "scheme" else {})})
           for sec, spec in CORE_SCHEMA.items()]
    for name in plugins.operators.names():
        out.append((re.compile(rf"^`\[steps\.{name}\]`"), plugins.operators.get(name).params))
    for name in plugins.boundaries.names():
        out.append((re.compile(rf"^\*\*`\[boundaries\.({name}\]`|<name>\]` type = \"{name}\")"),
                    plugins.boundaries.get(name).params))
    return out


def _rows():
    """(line number, heading params, keys, default cell) of every table row under a known
    heading; a heading of another kind ends the section."""
    plugins = Plugins()
    owners = _owners(plugins)
    spec = None
    for n, line in enumerate(GUIDE.read_text().splitlines(), 1):
        found = [s for pat, s in owners if pat.match(line)]
        if found:
            spec = found[0]
            continue
        if line.startswith("#") or line.startswith("**`["):
            spec = None
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")] if line.startswith("|") else []
        if spec is None or len(cells) < 3 or cells[0] in ("key", "---"):
            continue
        keys = re.findall(r"`([A-Za-z_0-9]+)`", cells[0])
        if keys and all(k in spec for k in keys):
            yield n, spec, keys, cells[1]


def _value(cell: str):
    text = cell.replace("`", "")
    try:
        return tomllib.loads(f"v = [{text}]")["v"]
    except tomllib.TOMLDecodeError:
        return None


def test_every_documented_default_is_the_declared_one():
    checked, wrong = 0, []
    for n, spec, keys, cell in _rows():
        values = _value(cell)
        if values is None or len(values) != len(keys):
            continue          # a default in words ("the scheme's", "(required)")
        for key, value in zip(keys, values):
            checked += 1
            if value != spec[key].default:
                wrong.append(f"docs/user-guide.md:{n}: {key} documented {value!r}, "
                             f"declared {spec[key].default!r}")
    assert wrong == []
    assert checked >= 70, checked        # the tables were found (measured: 74 rows)
