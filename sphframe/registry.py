"""Named registries that plugins add to, one per kind of plugin."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .errors import PluginError
from .params import suggest


@dataclass(frozen=True)
class Entry:
    """One registered item: its name, the object, a one-line description, who registered it."""

    name: str
    obj: Any
    doc: str
    plugin: str


class Registry:
    """A name -> object table for one kind of plugin (``"operators"``, ``"rheology"`` ...)."""

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, Entry] = {}
        self._current_plugin = "?"

    def add(self, name: str, obj: Any, doc: str | None = None) -> None:
        """Register ``obj`` under ``name``; a name registered twice is an error."""
        if not isinstance(name, str) or not name:
            raise PluginError(f"{self.kind}: names must be non-empty strings, got {name!r}")
        if name in self._entries:
            other = self._entries[name].plugin
            raise PluginError(f"{self.kind} {name!r} registered twice (by {other} and "
                              f"{self._current_plugin})")
        if doc is None:
            doc = (getattr(obj, "__doc__", None) or "").strip().splitlines()[:1]
            doc = doc[0] if doc else ""
        self._entries[name] = Entry(name, obj, doc, self._current_plugin)

    def get(self, name: str) -> Any:
        """The object registered as ``name``; KeyError with a suggestion otherwise."""
        try:
            return self._entries[name].obj
        except KeyError:
            raise KeyError(f"no {self.kind} named {name!r}{suggest(name, self._entries)}; "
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
