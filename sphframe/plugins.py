"""Loading plugins and filling the registries.

Everything that can go wrong while loading (an entry point that does not import, a hook name
that matches no spec, a hook with arguments the spec does not have, a name registered twice,
a registered object of the wrong type) is a :class:`PluginError` naming the plugin.
"""

from __future__ import annotations

import importlib.metadata
import inspect
import os
from pathlib import Path

import pluggy

from . import hookspecs
from .errors import CaseError, PluginError
from .interfaces import Boundary, Gauge, Operator, RheologyLaw, Scheme, Writer
from .params import suggest
from .registry import Registry

hookimpl = pluggy.HookimplMarker("sphframe")

ENTRY_POINT_GROUP = "sphframe"
#: Comma-separated entry-point names not to load (e.g. to bisect a misbehaving plugin).
DISABLE_ENV = "SPHFRAME_DISABLE_PLUGINS"

HOOK_PREFIX = "sphframe_"

#: kind -> (one item in messages, required base class or "path", names must be case-file keys)
REGISTRY_SPECS = {
    "operators": ("step operator", Operator, True),
    "rheology": ("rheology law", RheologyLaw, True),
    "boundaries": ("boundary type", Boundary, True),
    "writers": ("writer", Writer, True),
    "gauges": ("gauge type", Gauge, True),
    "cases": ("case", "path", False),
    "schemes": ("scheme", ("instance", Scheme), True),
}
REGISTRY_KINDS = tuple(REGISTRY_SPECS)

HOOK_NAMES = tuple(n for n in dir(hookspecs) if n.startswith(HOOK_PREFIX))


def installed_entry_points():
    """The installed plugin packages: every entry point of the ``sphframe`` group, the
    bundled plugins' and any other package's."""
    return importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)


def _one_line(text) -> str:
    return "; ".join(s.strip() for s in str(text).splitlines() if s.strip())


class _Manager(pluggy.PluginManager):
    """A pluggy manager that also refuses a ``sphframe_*`` function not marked as a hook
    (it would otherwise be silently ignored)."""

    def parse_hookimpl_opts(self, plugin, name):
        opts = super().parse_hookimpl_opts(plugin, name)
        if opts is None and name.startswith(HOOK_PREFIX):
            try:
                attr = inspect.getattr_static(plugin, name)
            except AttributeError:
                return None
            if isinstance(attr, (staticmethod, classmethod)):
                attr = attr.__func__
            if inspect.isfunction(attr):
                raise PluginError(
                    f"plugin {_display_name(plugin)!r}: function {name!r} looks like a hook but "
                    "is not marked @sphframe.hookimpl")
        return opts


def _display_name(plugin) -> str:
    name = getattr(plugin, "__name__", None)
    if isinstance(name, str) and name:
        return name
    return type(plugin).__name__


class Plugins:
    """The plugin manager plus one :class:`Registry` per kind of plugin.

    ``Plugins()`` loads everything found in the ``sphframe`` entry-point group (minus
    ``$SPHFRAME_DISABLE_PLUGINS``) and the ``extra`` plugin objects, checks that every
    ``sphframe_*`` function matches a hook spec, then asks each plugin to register.
    Raises :class:`sphframe.PluginError` (naming the plugin) when any of that fails.
    """

    def __init__(self, extra=(), entry_points: bool = True):
        if extra is None:
            extra = ()
        elif not isinstance(extra, (list, tuple, set, frozenset)):
            extra = (extra,)
        self.pm = _Manager("sphframe")
        self.pm.add_hookspecs(hookspecs)
        self.disabled = [n.strip() for n in os.environ.get(DISABLE_ENV, "").split(",")
                         if n.strip()]
        for name in self.disabled:
            self.pm.set_blocked(name)
        known = []
        if entry_points:
            known += self._load_entry_points()
        for plugin in extra:
            known.append(self._register(plugin, self._unique_name(plugin)))
        if entry_points:
            for name in self.disabled:
                if name not in known:
                    raise PluginError(f"${DISABLE_ENV} names {name!r}, which is no plugin"
                                      f"{suggest(name, known)}; plugins: {', '.join(known)}")
        self._check_hooks()
        self.registries = {kind: Registry(kind, *spec) for kind, spec in REGISTRY_SPECS.items()}
        for kind, reg in self.registries.items():
            hookname = f"sphframe_register_{kind}"
            for impl in getattr(self.pm.hook, hookname).get_hookimpls():
                reg._current_plugin = impl.plugin_name
                try:
                    impl.function(**{a: reg for a in impl.argnames})
                except (PluginError, CaseError):
                    raise
                except Exception as e:
                    raise PluginError(f"plugin {impl.plugin_name!r}: {hookname} failed: "
                                      f"{type(e).__name__}: {e}") from e
            reg._current_plugin = "?"

    # ------------------------------------------------------------------ loading
    def _load_entry_points(self) -> list[str]:
        names = []
        for ep in installed_entry_points():
            names.append(ep.name)
            if self.pm.has_plugin(ep.name) or self.pm.is_blocked(ep.name):
                continue
            try:
                plugin = ep.load()
            except Exception as e:
                raise PluginError(f"plugin {ep.name!r} (entry point {ep.value!r}) does not load: "
                                  f"{type(e).__name__}: {_one_line(e)}; run without it with "
                                  f"{DISABLE_ENV}={ep.name}") from e
            self._register(plugin, ep.name)
        return names

    def _unique_name(self, plugin) -> str:
        if self.pm.is_registered(plugin):
            return _display_name(plugin)
        base = _display_name(plugin)
        name, n = base, 1
        while self.pm.has_plugin(name):
            n += 1
            name = f"{base}#{n}"
        return name

    def _register(self, plugin, name: str) -> str:
        if self.pm.is_registered(plugin):
            raise PluginError(f"plugin {_display_name(plugin)!r} is loaded twice: it is already "
                              f"registered as {self.pm.get_name(plugin)!r}")
        try:
            self.pm.register(plugin, name=name)
        except pluggy.PluginValidationError as e:   # pluggy's message names the plugin
            raise PluginError(_one_line(e)) from None
        except ValueError as e:   # the same object or name twice
            raise PluginError(f"plugin {name!r}: {_one_line(e)}") from None
        return name

    def _check_hooks(self) -> None:
        """Every ``sphframe_*`` hook implementation must match a spec (a misspelt hook never
        goes unnoticed)."""
        for name in list(self.pm.hook.__dict__):
            if name.startswith("_"):
                continue
            caller = getattr(self.pm.hook, name)
            if caller.has_spec():
                continue
            for impl in caller.get_hookimpls():
                if impl.optionalhook:
                    continue
                raise PluginError(f"plugin {impl.plugin_name!r}: unknown hook {name!r}"
                                  f"{suggest(name, HOOK_NAMES)}; hooks: {', '.join(HOOK_NAMES)}")
        try:
            self.pm.check_pending()
        except pluggy.PluginValidationError as e:   # pragma: no cover - caught above
            raise PluginError(_one_line(e)) from None

    # ------------------------------------------------------------------ queries
    @property
    def hook(self):
        """The pluggy hook caller (``plugins.hook.sphframe_step_end(sim=...)``)."""
        return self.pm.hook

    def __getattr__(self, kind):
        regs = self.__dict__.get("registries", {})
        if kind in regs:
            return regs[kind]
        raise AttributeError(kind)

    def plugin_names(self) -> list[str]:
        """Names of the loaded plugins (entry-point names; extra plugins by their name)."""
        return sorted(name for name, _ in self.pm.list_name_plugin())

    def describe(self) -> list[tuple[str, str, str, str]]:
        """(plugin, kind, name, description) for everything registered, plus a ``hook`` row
        for every other hook a plugin implements."""
        rows = []
        for kind, reg in self.registries.items():
            for e in reg.entries():
                doc = str(e.obj) if isinstance(e.obj, Path) and not e.doc else e.doc
                rows.append((e.plugin, kind, e.name, doc))
        for name in HOOK_NAMES:
            if name.startswith("sphframe_register_"):
                continue
            for impl in getattr(self.pm.hook, name).get_hookimpls():
                rows.append((impl.plugin_name, "hook", name, ""))
        return sorted(rows)
