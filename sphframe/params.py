"""Declared parameters: every configurable value has a name, a default, a type, a range and a doc.

Operators, rheology laws, boundaries and writers declare their parameters as a mapping of
name -> :class:`Param`; the case loader validates a case-file table against it, so unknown
keys, wrong types and out-of-range values are rejected with a message naming the key.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any, Mapping

from .errors import CaseError

_TYPE_NAMES = {float: "a number", int: "an integer", str: "a string", bool: "true/false",
               list: "a list", dict: "a table"}


@dataclass(frozen=True)
class Param:
    """One declared parameter.

    ``kind`` is the Python type (float, int, str, bool, list, dict); ``gt``/``ge``/``le`` bound
    numbers; ``choices`` restricts strings (or is filled at validation time from a registry);
    ``length`` fixes a list's length (``"dim"`` for the spatial dimension); ``item`` is the type of
    list items. Units belong in the parameter's name (``mu_Pa_s``).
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
        if self.choices:
            parts.append("one of " + ", ".join(repr(c) for c in self.choices))
        return " ".join(parts)


def suggest(name: str, valid) -> str:
    """A ' (did you mean 'x'?)' hint for a misspelt name, or ''."""
    close = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _check_number(value, p: Param, src: str, key: str):
    bad = None
    if p.gt is not None and not value > p.gt:
        bad = f"> {p.gt:g}"
    elif p.ge is not None and not value >= p.ge:
        bad = f">= {p.ge:g}"
    elif p.le is not None and not value <= p.le:
        bad = f"<= {p.le:g}"
    if bad or value != value:
        raise CaseError(src, key, f"value {value!r} is out of range: must be {bad or 'a finite number'}")


def coerce(value, p: Param, src: str, key: str, dim: int | None = None):
    """Check one value against its declaration and return it in canonical form."""
    allowed = p.describe()
    if p.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CaseError(src, key, f"value {value!r} has the wrong type: expected {allowed}")
        value = float(value)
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
        if p.choices and value not in p.choices:
            raise CaseError(src, key, f"value {value!r} is not allowed{suggest(value, p.choices)}: "
                                      f"must be one of {', '.join(map(repr, p.choices))}")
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


def validate(table: Mapping | None, spec: Mapping[str, Param], src: str, prefix: str,
             dim: int | None = None, choices: Mapping[str, tuple] | None = None) -> dict:
    """Validate a case-file table against ``spec``; return it with defaults filled in.

    ``prefix`` is the dotted path of the table (for messages); ``choices`` supplies allowed
    values known only at run time (registry names) per key.
    """
    table = dict(table or {})
    if not isinstance(table, dict):
        raise CaseError(src, prefix, f"expected a table, got {table!r}")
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
        out[name] = coerce(table[name], p, src, key, dim) if name in table else p.default
    return out
