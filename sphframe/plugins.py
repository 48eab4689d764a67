"""Loading plugins and filling the registries."""

from __future__ import annotations

import os

import pluggy

from . import hookspecs
from .registry import Registry

hookimpl = pluggy.HookimplMarker("sphframe")

ENTRY_POINT_GROUP = "sphframe"
#: Comma-separated entry-point names not to load (e.g. to bisect a misbehaving plugin).
DISABLE_ENV = "SPHFRAME_DISABLE_PLUGINS"

REGISTRY_KINDS = ("operators", "rheology", "boundaries", "writers", "cases")


class Plugins:
    """The plugin manager plus one :class:`Registry` per kind of plugin.

    ``Plugins()`` loads everything found in the ``sphframe`` entry-point group (minus
    ``$SPHFRAME_DISABLE_PLUGINS``) and the ``extra`` plugin objects, checks that every
    ``sphframe_*`` function matches a hook spec, then asks each plugin to register.
    """

    def __init__(self, extra=(), entry_points: bool = True):
        self.pm = pluggy.PluginManager("sphframe")
        self.pm.add_hookspecs(hookspecs)
        for name in filter(None, os.environ.get(DISABLE_ENV, "").split(",")):
            self.pm.set_blocked(name.strip())
        if entry_points:
            self.pm.load_setuptools_entrypoints(ENTRY_POINT_GROUP)
        for plugin in extra:
            self.pm.register(plugin)
        self.pm.check_pending()
        self.registries = {kind: Registry(kind) for kind in REGISTRY_KINDS}
        for kind, reg in self.registries.items():
            hook = getattr(self.pm.hook, f"sphframe_register_{kind}")
            for impl in reversed(hook.get_hookimpls()):
                reg._current_plugin = impl.plugin_name
                impl.function(**{a: reg for a in impl.argnames})
            reg._current_plugin = "?"

    @property
    def hook(self):
        """The pluggy hook caller (``plugins.hook.sphframe_step_end(sim=...)``)."""
        return self.pm.hook

    def __getattr__(self, kind):
        regs = self.__dict__.get("registries", {})
        if kind in regs:
            return regs[kind]
        raise AttributeError(kind)

    def describe(self) -> list[tuple[str, str, str, str]]:
        """(plugin, kind, name, description) for everything registered."""
        rows = []
        for kind, reg in self.registries.items():
            for e in reg.entries():
                rows.append((e.plugin, kind, e.name, e.doc))
        return sorted(rows)
