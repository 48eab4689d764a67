"""The Python entry point: ``sphframe.run(case, **overrides)``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from .case import apply_overrides, read_toml, resolve
from .errors import CaseError
from .plugins import Plugins
from .scheduler import Simulation

#: Keyword shortcuts of :func:`run` (and the CLI) -> dotted case keys.
SHORTCUTS = {"tf": "time.end_s", "dx": "particles.dx_m", "dt": "time.dt_s",
             "out": "output.dir", "threads": "run.threads"}


@dataclass
class RunResult:
    """What :func:`run` returns: final ``particles``, the ``summary`` dict, the resolved
    ``case`` and the output folder ``out_dir``."""

    particles: Any
    summary: dict
    case: dict
    out_dir: Path


def find_case(name_or_path, plugins: Plugins) -> Path:
    """A case path: an existing file, or the name of a bundled case (``sphframe cases``)."""
    p = Path(name_or_path)
    if p.is_file() or p.suffix == ".toml" or "/" in str(name_or_path):
        return p
    if str(name_or_path) in plugins.cases:
        return Path(plugins.cases.get(str(name_or_path)))
    return p


def prepare(case: str | Path | Mapping, overrides: Mapping[str, Any] | None = None,
            plugins=(), entry_points: bool = True) -> Simulation:
    """Load, layer and validate a case and build the :class:`Simulation` without running it."""
    pl = Plugins(extra=plugins, entry_points=entry_points)
    if isinstance(case, Mapping):
        raw, src = dict(case), "<dict>"
    else:
        path = find_case(case, pl)
        raw, src = read_toml(path), str(path)
    dotted = {}
    for k, v in (overrides or {}).items():
        dotted[SHORTCUTS.get(k, k)] = v
    raw = apply_overrides(raw, dotted, src)
    resolved = resolve(raw, pl, src)
    return Simulation(resolved, pl, src)


def run(case: str | Path | Mapping, plugins=(), entry_points: bool = True,
        **overrides) -> RunResult:
    """Run a case (a TOML path, a bundled case name or a dict) and return a :class:`RunResult`.

    ``overrides`` are dotted case keys given with ``__`` for ``.`` (``output__interval_s=0.02``)
    or the shortcuts ``tf``, ``dx``, ``dt``, ``out``, ``threads``. ``plugins`` are extra plugin
    objects (modules or instances with ``@sphframe.hookimpl`` functions).
    Raises :class:`CaseError` for bad input and :class:`RunAborted` if the run blows up.
    """
    dotted = {k.replace("__", "."): v for k, v in overrides.items()}
    sim = prepare(case, dotted, plugins=plugins, entry_points=entry_points)
    summary = sim.run()
    return RunResult(sim.particles, summary, sim.case, sim.out_dir)


__all__ = ["run", "prepare", "RunResult", "CaseError"]
