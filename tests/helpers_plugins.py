"""Test-made plugins: one object that registers one thing through one hook."""

from __future__ import annotations

import pytest

import sphframe
from sphframe import PluginError, Plugins


def registering(kind: str, name: str, obj, label: str = "Registers"):
    """A plugin (an instance of a class called ``label``) whose one hook,
    ``sphframe_register_<kind>``, adds ``obj`` under ``name``."""

    def register(self, registry):
        registry.add(name, obj)

    return type(label, (), {f"sphframe_register_{kind}": sphframe.hookimpl(register)})()


def refusal(*plugins, **kwargs) -> str:
    """The message of the PluginError that loading ``plugins`` raises."""
    with pytest.raises(PluginError) as info:
        Plugins(extra=list(plugins), **kwargs)
    return str(info.value)
