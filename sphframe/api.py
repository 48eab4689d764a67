"""The Python entry point: ``sphframe.run(case, **overrides)``."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from . import checkpoint, rundir
from .case import toml_value, apply_overrides, read_toml, resolve
from .errors import CaseError, PluginError
from .params import suggest
from .plugins import Plugins
from .scheduler import Simulation

#: Keyword shortcuts of :func:`run` (and the CLI) -> dotted case keys.
SHORTCUTS = {"tf": "time.end_s", "dx": "particles.dx_m", "dt": "time.dt_s",
             "out": "output.dir", "threads": "run.threads"}


def expand_shortcuts(keys: Mapping[str, Any] | None) -> tuple[dict, dict]:
    """``keys`` (dotted case keys or the :data:`SHORTCUTS`) as dotted keys, and the keys that
    a shortcut implies: a given ``dt`` is a fixed step, ``{"time.step": "fixed"}``, unless
    ``keys`` set ``time.step`` themselves."""
    dotted = {SHORTCUTS.get(k, k): v for k, v in (keys or {}).items()}
    fixed = (keys or {}).get("dt") is not None and "time.step" not in dotted
    return dotted, ({"time.step": "fixed"} if fixed else {})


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
        law_changed = (k == "rheology.law" and key.startswith("rheology.")
                       and key != "rheology.law")
        if key and (related or law_changed):
            msg = e.detail
            try:
                shown = toml_value(v)
            except TypeError:
                shown = repr(v)
            note = (f"set by the override {k}={shown}" if related else
                    f"the override {k}={shown} chose another law and dropped the case's "
                    f"[rheology] parameters: give the new law's with --set rheology.<key>=...")
            new = CaseError(e.source, e.key, f"{msg} ({note})")
            new.__cause__ = e.__cause__
            return new
    return e


def _plugin_list(plugins):
    if plugins is None:
        return ()
    if isinstance(plugins, (list, tuple, set, frozenset)):
        return tuple(plugins)
    return (plugins,)


def load_case(case: str | Path | Mapping, overrides: Mapping[str, Any] | None = None,
              plugins=(), entry_points: bool = True) -> tuple[dict, Plugins, str]:
    """Load, layer and validate a case: ``(resolved case, plugins, source name)``.

    ``overrides`` maps dotted keys (or the shortcuts ``tf``, ``dx``, ``dt``, ``out``,
    ``threads``) to values; ``dt`` also sets ``time.step = "fixed"``. Raises
    :class:`CaseError` for bad input and :class:`PluginError` when a plugin does not load.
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
    dotted, implied = expand_shortcuts(overrides)
    dotted.update(implied)
    law = dotted.get("rheology.law")
    table = raw.get("rheology") if isinstance(raw, dict) else None
    if isinstance(law, str) and isinstance(table, dict) and table.get("law") != law:
        # another law: the old one's parameters mean nothing to it
        raw = {**raw, "rheology": {}}
    try:
        raw = apply_overrides(raw, dotted, src)
        return resolve(raw, pl, src), pl, src
    except CaseError as e:
        new = _override_error(e, dotted)
        if new is e:
            raise
        raise new from None


def prepare(case: str | Path | Mapping, overrides: Mapping[str, Any] | None = None,
            plugins=(), entry_points: bool = True) -> Simulation:
    """Load, layer and validate a case (:func:`load_case`) and build the
    :class:`Simulation` without running it; nothing is written.

    Raises :class:`CaseError` for bad input, :class:`PluginError` when a plugin does not load
    and :class:`PluginFailed` when one raises while the run is set up.
    """
    resolved, pl, src = load_case(case, overrides, plugins, entry_points)
    return Simulation(resolved, pl, src)


def make_output_dir(sim: Simulation, overwrite: bool = False) -> None:
    """Claim the output folder for a new run (see :mod:`sphframe.rundir`): a folder holding
    another run is refused unless ``overwrite``; a bad ``output.dir`` is a CaseError."""
    rundir.claim(sim.out_dir, sim.source, overwrite, sim.case["case"]["name"])


def resume_simulation(run_dir, plugins=(), entry_points: bool = True,
                      threads: int | None = None) -> tuple[Simulation, dict]:
    """The :class:`Simulation` of a stopped run, restored from its newest checkpoint, and
    that checkpoint's ``meta`` to pass to :meth:`Simulation.run` as ``resume``. The run is set
    up again from its ``case.toml`` with the thread count it ran with (or ``threads``), which
    keeps a resumed run bit for bit the run it continues. Raises :class:`CaseError` if
    ``run_dir`` is no run folder, has no usable checkpoint or has completed."""
    folder = Path(run_dir)
    src = str(folder)
    if not rundir.is_run(folder):
        raise CaseError(src, None, "is not a folder written by `sphframe run` (it has no "
                                   f"{rundir.MARKER} file): nothing to resume")
    summary = folder / "summary.json"
    if summary.is_file():
        try:
            done = json.loads(summary.read_text())
        except (OSError, ValueError):
            done = {}
        if done.get("status") == "completed":
            raise CaseError(src, None, f"the run completed at t = {done.get('t_end_s')} s: "
                                       "nothing to resume")
    found = checkpoint.listing(folder)
    if not found:
        raise CaseError(src, None, f"has no checkpoint in {checkpoint.FOLDER}/ to resume from "
                                   "(set [checkpoint] interval_s or wall_interval_s)")
    problems = []
    for path in reversed(found):      # the newest readable one
        try:
            arrays, meta = checkpoint.read(path)
            break
        except checkpoint.CheckpointError as e:
            problems.append(str(e))
    else:
        raise CaseError(src, None, "no readable checkpoint: " + "; ".join(problems))
    import numba
    saved_threads = meta["recorder"].get("threads", 0)
    if threads is None and saved_threads and saved_threads <= numba.config.NUMBA_NUM_THREADS:
        threads = saved_threads
    overrides = {"output.dir": str(folder)}
    if threads is not None:
        overrides["run.threads"] = threads
    resolved, pl, _ = load_case(folder / "case.toml", overrides, plugins, entry_points)
    sim = Simulation(resolved, pl, str(folder / "case.toml"))
    try:
        sim.restore(arrays, meta)
    except checkpoint.CheckpointError as e:
        raise CaseError(src, None, f"{path.name}: {e}") from None
    return sim, meta


def run(case: str | Path | Mapping, plugins=(), entry_points: bool = True,
        overwrite: bool = False, **overrides) -> RunResult:
    """Run a case (a TOML path, a bundled case name or a dict) and return a :class:`RunResult`.

    ``overrides`` are dotted case keys given with ``__`` for ``.`` (``output__interval_s=0.02``)
    or the shortcuts ``tf``, ``dx``, ``dt``, ``out``, ``threads``. ``plugins`` are extra plugin
    objects (modules or instances with ``@sphframe.hookimpl`` functions). ``overwrite``
    replaces an earlier run in the output folder (which is otherwise refused).
    Raises :class:`CaseError` for bad input, :class:`PluginError` when a plugin does not load,
    :class:`RunAborted` if the run blows up, :class:`PluginFailed` if a plugin raises and
    :class:`RunInterrupted` after SIGINT/SIGTERM.
    """
    dotted = {k.replace("__", "."): v for k, v in overrides.items()}
    sim = prepare(case, dotted, plugins=plugins, entry_points=entry_points)
    make_output_dir(sim, overwrite)
    summary = sim.run()
    return RunResult(sim.particles, summary, sim.case, sim.out_dir)


def resume(run_dir, plugins=(), entry_points: bool = True,
           threads: int | None = None) -> RunResult:
    """Continue a stopped run in ``run_dir`` from its newest checkpoint to its end time."""
    sim, meta = resume_simulation(run_dir, plugins, entry_points, threads)
    summary = sim.run(resume=meta)
    return RunResult(sim.particles, summary, sim.case, sim.out_dir)


__all__ = ["run", "resume", "prepare", "load_case", "RunResult", "CaseError", "PluginError"]
