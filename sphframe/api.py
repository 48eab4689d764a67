"""The Python entry point: ``sphframe.run(case, **overrides)``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from .case import _toml_value, apply_overrides, read_toml, resolve
from .errors import CaseError, PluginError
from .params import suggest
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


def _looks_like_path(name_or_path) -> bool:
    """A file name (``x.toml``, ``dir/x``) rather than the name of a bundled case."""
    text = str(name_or_path)
    return isinstance(name_or_path, Path) or text.endswith(".toml") or "/" in text or "\\" in text


def find_case(name_or_path, plugins: Plugins) -> Path:
    """A case path: an existing file, or the name of a bundled case (``sphframe cases``).

    Raises :class:`CaseError` if it is neither.
    """
    text = str(name_or_path)
    p = Path(name_or_path)
    if p.is_file():
        return p
    looks_like_path = _looks_like_path(name_or_path)
    if not looks_like_path and text in plugins.cases:
        return Path(plugins.cases.get(text))
    if looks_like_path or p.exists():
        read_toml(p)            # raises the precise error (missing, folder ...)
        return p
    bundled = plugins.cases.names()
    raise CaseError(text, None, "no such case file, and no bundled case of that name"
                    f"{suggest(text, bundled)}; bundled cases: {', '.join(bundled) or '(none)'}")


def _override_error(e: CaseError, dotted: Mapping[str, Any]) -> CaseError:
    """``e`` with a note naming the override that set the offending key, if one did."""
    key = e.key or ""
    for k, v in dotted.items():
        related = (key == k or key.startswith(k + ".") or key.startswith(k + "[")
                   or k.startswith(key + ".") or k.startswith(key + "["))
        if key and related:
            prefix = str(CaseError(e.source, e.key, ""))
            msg = str(e)[len(prefix):] if str(e).startswith(prefix) else str(e)
            try:
                shown = _toml_value(v)
            except TypeError:
                shown = repr(v)
            new = CaseError(e.source, e.key, f"{msg} (set by the override {k}={shown})")
            new.__cause__ = e.__cause__
            return new
    return e


def _plugin_list(plugins):
    if plugins is None:
        return ()
    if isinstance(plugins, (list, tuple, set, frozenset)):
        return tuple(plugins)
    return (plugins,)


def prepare(case: str | Path | Mapping, overrides: Mapping[str, Any] | None = None,
            plugins=(), entry_points: bool = True) -> Simulation:
    """Load, layer and validate a case and build the :class:`Simulation` without running it.

    ``overrides`` maps dotted keys (or the shortcuts ``tf``, ``dx``, ``dt``, ``out``,
    ``threads``) to values; ``dt`` also sets ``time.step = "fixed"``. Raises :class:`CaseError` for bad input and
    :class:`PluginError` when a plugin does not load; nothing is written.
    """
    if not isinstance(case, (Mapping, str, Path)):
        raise CaseError(repr(case), None, "a case is a path to a TOML file, the name of a "
                                          "bundled case or a dict")
    raw = None
    if isinstance(case, Mapping):
        raw, src = dict(case), "<dict>"
    elif _looks_like_path(case):            # read it before loading plugins: fail fast
        raw, src = read_toml(case), str(case)
    pl = Plugins(extra=_plugin_list(plugins), entry_points=entry_points)
    if raw is None:
        path = find_case(case, pl)
        raw, src = read_toml(path), str(path)
    dotted = {}
    for k, v in (overrides or {}).items():
        dotted[SHORTCUTS.get(k, k)] = v
        if k == "dt" and v is not None:   # a given step is a fixed step
            dotted.setdefault("time.step", "fixed")
    try:
        raw = apply_overrides(raw, dotted, src)
        resolved = resolve(raw, pl, src)
        return Simulation(resolved, pl, src)
    except CaseError as e:
        new = _override_error(e, dotted)
        if new is e:
            raise
        raise new from None


def make_output_dir(sim: Simulation) -> None:
    """Create the output folder now, so that a bad ``output.dir`` is a CaseError."""
    try:
        sim.out_dir.mkdir(parents=True, exist_ok=True)
        probe = sim.out_dir / ".sphframe-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise CaseError(sim.source, "output.dir", f"value {str(sim.out_dir)!r}: cannot write "
                        f"there: {e.strerror or e}") from None


def run(case: str | Path | Mapping, plugins=(), entry_points: bool = True,
        **overrides) -> RunResult:
    """Run a case (a TOML path, a bundled case name or a dict) and return a :class:`RunResult`.

    ``overrides`` are dotted case keys given with ``__`` for ``.`` (``output__interval_s=0.02``)
    or the shortcuts ``tf``, ``dx``, ``dt``, ``out``, ``threads``. ``plugins`` are extra plugin
    objects (modules or instances with ``@sphframe.hookimpl`` functions).
    Raises :class:`CaseError` for bad input, :class:`PluginError` when a plugin does not load
    and :class:`RunAborted` if the run blows up.
    """
    dotted = {k.replace("__", "."): v for k, v in overrides.items()}
    sim = prepare(case, dotted, plugins=plugins, entry_points=entry_points)
    make_output_dir(sim)
    summary = sim.run()
    return RunResult(sim.particles, summary, sim.case, sim.out_dir)


__all__ = ["run", "prepare", "RunResult", "CaseError", "PluginError"]
