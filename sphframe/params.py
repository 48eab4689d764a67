"""Declared parameters: every configurable value has a name, a default, a type, a range and a doc.

Operators, rheology laws, boundaries and writers declare their parameters as a mapping of
name -> :class:`Param`; the case loader validates a case-file table against it, so unknown
keys, wrong types and out-of-range values are rejected with a message naming the key.
"""

from __future__ import annotations

import copy
import difflib
import math
import os
from dataclasses import dataclass
from typing import Any, Mapping

from .errors import CaseError

class _Required:
    """The default of a parameter that has none: the case must give it."""

    def __repr__(self) -> str:
        return "(required)"


#: ``Param(REQUIRED, ...)``: a parameter the case file must set (a missing one is a CaseError)
REQUIRED = _Required()

_TYPE_NAMES = {float: "a number", int: "an integer", str: "a string", bool: "true/false",
               list: "a list", dict: "a table"}


@dataclass(frozen=True)
class Param:
    """One declared parameter.

    ``kind`` is the Python type (float, int, str, bool, list, dict); ``gt``/``ge``/``le`` bound
    numbers; ``choices`` restricts strings (or is filled at validation time from a registry);
    ``length`` fixes a list's length (``"dim"`` for the spatial dimension); ``item`` is the type of
    list items. ``path`` marks a string that names a file: a relative one is taken relative to
    the case file's folder and kept absolute in the resolved case, so that the run folder's
    ``case.toml`` (a rerun, ``--resume``, a sweep's member) finds the same file. Units belong in
    the parameter's name (``mu_Pa_s``).
    """

    default: Any
    doc: str
    kind: type = float
    gt: float | None = None
    ge: float | None = None
    le: float | None = None
    choices: tuple | None = None
    length: int | str | None = None
    item: type = float
    path: bool = False

    def describe(self) -> str:
        """What values are allowed, in words (used in error messages and docs)."""
        parts = [_TYPE_NAMES.get(self.kind, self.kind.__name__)]
        if self.kind is list:
            parts = [f"a list of {_TYPE_NAMES.get(self.item, 'values').split(' ', 1)[-1]}s"]
            if self.length is not None:
                parts.append(f"of length {self.length}")
        if self.gt is not None:
            parts.append(f"> {self.gt:g}")
        if self.ge is not None:
            parts.append(f">= {self.ge:g}")
        if self.le is not None:
            parts.append(f"<= {self.le:g}")
        if self.choices is not None:
            parts.append("one of " + (", ".join(repr(c) for c in self.choices) or "(none registered)"))
        return " ".join(parts)


def _is_file_source(src: str) -> bool:
    """Whether a case's source names a file (not ``<dict>`` or a command-line flag)."""
    return bool(src) and not src.startswith(("<", "-"))


def suggest(name: str, valid) -> str:
    """A ' (did you mean 'x'?)' hint for a misspelt name, or ''."""
    close = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _bounds(p: Param) -> str:
    return " and ".join(f"{op} {v:g}" for op, v in ((">", p.gt), (">=", p.ge), ("<=", p.le))
                        if v is not None)


def _check_number(value, p: Param, src: str, key: str):
    if value != value or value in (math.inf, -math.inf):
        bounds = _bounds(p)
        raise CaseError(src, key, f"value {value!r} is not allowed: must be a finite number"
                                  f"{' ' + bounds if bounds else ''}")
    bad = None
    if p.gt is not None and not value > p.gt:
        bad = f"> {p.gt:g}"
    elif p.ge is not None and not value >= p.ge:
        bad = f">= {p.ge:g}"
    elif p.le is not None and not value <= p.le:
        bad = f"<= {p.le:g}"
    if bad:
        raise CaseError(src, key, f"value {value!r} is out of range: must be {bad}")


def coerce(value, p: Param, src: str, key: str, dim: int | None = None):
    """Check one value against its declaration and return it in canonical form."""
    allowed = p.describe()
    if p.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CaseError(src, key, f"value {value!r} has the wrong type: expected {allowed}")
        try:
            value = float(value)
        except OverflowError:
            raise CaseError(src, key, f"value {value!r} is too large: expected {allowed}") from None
        _check_number(value, p, src, key)
    elif p.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise CaseError(src, key, f"value {value!r} has the wrong type: expected {allowed}")
        _check_number(value, p, src, key)
    elif p.kind is bool:
        if not isinstance(value, bool):
            raise CaseError(src, key, f"value {value!r} has the wrong type: expected {allowed}")
    elif p.kind is str:
        if not isinstance(value, str):
            raise CaseError(src, key, f"value {value!r} has the wrong type: expected {allowed}")
        if p.choices is not None and value not in p.choices:
            if not p.choices:
                raise CaseError(src, key, f"value {value!r} is not allowed: none are registered "
                                          "(is a plugin missing or disabled? see `sphframe plugins`)")
            raise CaseError(src, key, f"value {value!r} is not allowed{suggest(value, p.choices)}: "
                                      f"must be one of {', '.join(map(repr, p.choices))}")
        if p.path and value and not os.path.isabs(value) and _is_file_source(src):
            value = os.path.abspath(os.path.join(os.path.dirname(src), value))
    elif p.kind is list:
        if not isinstance(value, (list, tuple)):
            raise CaseError(src, key, f"value {value!r} has the wrong type: expected {allowed}")
        n = dim if p.length == "dim" else p.length
        if n is not None and len(value) != n:
            raise CaseError(src, key, f"value {value!r} has {len(value)} entries: expected {n}")
        item = Param(None, "", kind=p.item, choices=p.choices)
        value = [coerce(v, item, src, f"{key}[{i}]", dim) for i, v in enumerate(value)]
    elif p.kind is dict:
        if not isinstance(value, dict):
            raise CaseError(src, key, f"value {value!r} has the wrong type: expected {allowed}")
    return value


def _fresh(default):
    """A default value the caller may modify (lists and tables are copied)."""
    return copy.deepcopy(default) if isinstance(default, (list, dict)) else default


def validate(table: Mapping | None, spec: Mapping[str, Param], src: str, prefix: str,
             dim: int | None = None, choices: Mapping[str, tuple] | None = None) -> dict:
    """Validate a case-file table against ``spec``; return it with defaults filled in.

    ``prefix`` is the dotted path of the table (for messages); ``choices`` supplies allowed
    values known only at run time (registry names) per key.
    """
    if table is None:
        table = {}
    if not isinstance(table, Mapping):
        raise CaseError(src, prefix, f"value {table!r} has the wrong type: expected a table "
                                     f"([{prefix}] or {prefix} = {{ ... }})")
    table = dict(table)
    out = {}
    for name in table:
        if name not in spec:
            allowed = ", ".join(sorted(spec)) or "(no keys)"
            raise CaseError(src, f"{prefix}.{name}" if prefix else name,
                            f"unknown key{suggest(name, spec)}; allowed keys here: {allowed}")
    for name, p in spec.items():
        if choices and name in choices:
            p = Param(**{**p.__dict__, "choices": tuple(choices[name])})
        key = f"{prefix}.{name}" if prefix else name
        out[name] = (coerce(table[name], p, src, key, dim) if name in table
                     else _fresh(p.default))
    return out
