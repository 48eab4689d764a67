"""The hooks a sphframe plugin may implement (pluggy, project name ``sphframe``).

A plugin is a module or object with functions marked ``@sphframe.hookimpl`` and named like the
specs below. It is found through the entry-point group ``sphframe`` in its package metadata, or
passed explicitly (``sphframe.run(case, plugins=[obj])``). Implementations may take fewer
arguments than the spec. A hook name with the ``sphframe_`` prefix that matches no spec makes
loading fail (``check_pending``), so a misspelt hook never goes unnoticed.
"""

from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("sphframe")


@hookspec
def sphframe_register_operators(registry):
    """Called once at start-up: add step operators with ``registry.add(name, cls, doc)``.

    ``cls`` is a :class:`sphframe.Operator` subclass. Its ``name`` appears in the case file's
    ``scheme.steps`` list and its parameters in the table ``[steps.<name>]``. Returns nothing.
    """


@hookspec
def sphframe_register_rheology(registry):
    """Called once at start-up: add rheology laws with ``registry.add(name, cls, doc)``.

    ``cls`` is a :class:`sphframe.RheologyLaw` subclass, a pure apparent viscosity
    ``eta(gamma_dot)`` [Pa s] with declared parameters (units in their names). The case key
    ``rheology.law`` selects one. Returns nothing.
    """


@hookspec
def sphframe_register_boundaries(registry):
    """Called once at start-up: add boundary types with ``registry.add(name, cls, doc)``.

    ``cls`` is a :class:`sphframe.Boundary` subclass (walls, wavemakers). Each table
    ``[boundaries.<name>]`` of the case file instantiates one. Returns nothing.
    """


@hookspec
def sphframe_register_gauges(registry):
    """Called once at start-up: add gauge types with ``registry.add(name, cls, doc)``.

    ``cls`` is a :class:`sphframe.Gauge` subclass (surface elevation, pressure and velocity
    probes). Each table ``[gauges.<name>]`` (with ``type``) of the case file instantiates one;
    the run records them in ``gauges.nc``. Returns nothing.
    """


@hookspec
def sphframe_register_writers(registry):
    """Called once at start-up: add output writers with ``registry.add(name, cls, doc)``.

    ``cls`` is a :class:`sphframe.Writer` subclass; ``output.writers`` lists those used.
    Returns nothing.
    """


@hookspec
def sphframe_register_cases(registry):
    """Called once at start-up: add bundled case files with ``registry.add(name, path, doc)``.

    ``path`` is a :class:`pathlib.Path` to a TOML case; ``sphframe cases`` lists them and
    ``sphframe run NAME`` accepts the name. Returns nothing.
    """


@hookspec
def sphframe_register_schemes(registry):
    """Called once at start-up: add named schemes with ``registry.add(name, scheme, doc)``.

    ``scheme`` is a :class:`sphframe.Scheme`: the ordered step list and the parameter defaults
    it needs. A case selects one with ``[scheme] name = "<name>"`` (default ``"default"``)
    and may replace its step list with ``[scheme] steps = [...]``. Returns nothing.
    """


@hookspec
def sphframe_configure(case):
    """Called after the case is resolved and validated, before particles are made.

    ``case`` is the resolved :class:`dict` (read-only by convention). A plugin may raise
    :class:`sphframe.CaseError` to reject a combination of settings. Returns nothing.
    """


@hookspec
def sphframe_run_start(sim):
    """Called once after set-up, before the first step, and again when a stopped run resumes
    (``sim.t`` > 0 then); ``sim`` is the :class:`sphframe.Simulation` (particles, neighbours,
    time). Returns nothing."""


@hookspec
def sphframe_step_end(sim):
    """Called after every completed step (``sim.t``, ``sim.step``, ``sim.particles``).

    Keep it cheap: it runs on the hot path. Returns nothing.
    """


@hookspec
def sphframe_run_end(sim, summary):
    """Called once when the run ends, whatever the end (``summary["status"]`` is
    ``completed``, ``aborted``, ``failed`` or ``interrupted``); ``summary`` is the
    :class:`dict` written to ``summary.json``, which a plugin may extend. Returns nothing."""
