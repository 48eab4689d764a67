"""Named registries that plugins add to, one per kind of plugin."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import PluginError
from .params import Param, suggest

#: Names that appear as case-file keys (``[steps.<name>]``, ``--set steps.<name>.x=``) must be
#: bare TOML keys without dots.
_KEY_NAME = re.compile(r"^[A-Za-z0-9_-]+$")


@dataclass(frozen=True)
class Entry:
    """One registered item: its name, the object, a one-line description, who registered it."""

    name: str
    obj: Any
    doc: str
    plugin: str


def first_paragraph(text: str | None) -> str:
    """The first paragraph of a docstring, on one line."""
    para = []
    for line in (text or "").strip().splitlines():
        if not line.strip():
            break
        para.append(line.strip())
    return " ".join(para)


class Registry:
    """A name -> object table for one kind of plugin (``"operators"``, ``"rheology"`` ...).

    ``what`` names one item in messages (``"step operator"``); ``base`` is the class every
    registered object must subclass (``None``: any object; ``"path"``: a case-file path);
    ``key_names`` requires names usable as case-file keys.
    """

    def __init__(self, kind: str, what: str | None = None, base: Any = None,
                 key_names: bool = False):
        self.kind = kind
        self.what = what or kind
        self.base = base
        self.key_names = key_names
        self._entries: dict[str, Entry] = {}
        self._current_plugin = "?"

    def _check(self, name: str, obj: Any) -> None:
        who = f"plugin {self._current_plugin!r}: {self.what} {name!r}"
        if self.base == "path":
            if not isinstance(obj, (str, Path)):
                raise PluginError(f"{who}: expected a path to a TOML case file, got {obj!r}")
            return
        if isinstance(self.base, tuple):  # ("instance", cls): registered objects are instances
            if not isinstance(obj, self.base[1]):
                raise PluginError(f"{who}: expected a sphframe.{self.base[1].__name__}, "
                                  f"got {obj!r}")
            return
        if self.base is not None:
            if not (isinstance(obj, type) and issubclass(obj, self.base)):
                raise PluginError(f"{who}: expected a subclass of sphframe.{self.base.__name__}, "
                                  f"got {obj!r}")
            params = getattr(obj, "params", {})
            if not isinstance(params, dict):
                raise PluginError(f"{who}: 'params' must be a dict of name -> sphframe.Param, "
                                  f"got {type(params).__name__}")
            for k, p in params.items():
                if not isinstance(k, str) or not _KEY_NAME.match(k):
                    raise PluginError(f"{who}: parameter name {k!r} is not a plain key "
                                      "(letters, digits, '_' or '-')")
                if not isinstance(p, Param):
                    raise PluginError(f"{who}: parameter {k!r} must be a sphframe.Param, "
                                      f"got {p!r}")

    def add(self, name: str, obj: Any, doc: str | None = None) -> None:
        """Register ``obj`` under ``name``; a name registered twice is an error."""
        if not isinstance(name, str) or not name:
            raise PluginError(f"plugin {self._current_plugin!r}: {self.kind}: names must be "
                              f"non-empty strings, got {name!r}")
        if self.key_names and not _KEY_NAME.match(name):
            raise PluginError(f"plugin {self._current_plugin!r}: {self.what} name {name!r} is not "
                              "a plain key (letters, digits, '_' or '-'; no dots or spaces)")
        if name in self._entries:
            other = self._entries[name].plugin
            raise PluginError(f"{self.what} {name!r} registered twice: by plugin {other!r} and "
                              f"by plugin {self._current_plugin!r}")
        self._check(name, obj)
        if doc is None:
            doc = first_paragraph(getattr(obj, "__doc__", None))
        self._entries[name] = Entry(name, obj, str(doc), self._current_plugin)

    def get(self, name: str) -> Any:
        """The object registered as ``name``; KeyError with a suggestion otherwise."""
        try:
            return self._entries[name].obj
        except KeyError:
            raise KeyError(f"no {self.what} named {name!r}{suggest(name, self._entries)}; "
                           f"known: {', '.join(self.names()) or '(none)'}") from None

    def names(self) -> list[str]:
        """Registered names, sorted."""
        return sorted(self._entries)

    def entries(self) -> list[Entry]:
        """All entries, sorted by name."""
        return [self._entries[n] for n in self.names()]

    def __contains__(self, name: str) -> bool:
        return name in self._entries

    def __len__(self) -> int:
        return len(self._entries)
