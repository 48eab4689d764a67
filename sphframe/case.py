"""Case files: TOML, one schema, layered configuration (defaults <- case file <- overrides).

The core sections are declared here; the tables of plugins (``[rheology]``, ``[boundaries.X]``,
``[steps.X]``, ``[writers.X]``) are validated against the parameters the plugin declares.
Every error is a :class:`CaseError` naming the file, the dotted key, the value and what is
allowed.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from pathlib import Path
from typing import Any, Mapping

from .errors import CaseError
from .kernels import KERNEL_NAMES
from .params import REQUIRED, Param, suggest, validate
from .sizing import BYTES_PER_PARTICLE, memory_limit_bytes


CORE_SCHEMA: dict[str, dict[str, Param]] = {
    "case": {
        "name": Param("case", "short name; the default output folder is results/<name>", str),
        "description": Param("", "one line shown by `sphframe cases`", str),
    },
    "time": {
        "end_s": Param(1.0, "simulated end time", ge=0.0),
        "step": Param("adaptive", "'adaptive': dt = min(cfl h/|v|max, force sqrt(h/|a|max), "
                      "dt_max_s, the steps' own limits), shortened to land on every frame; "
                      "'fixed': dt = dt_s throughout", str, choices=("adaptive", "fixed")),
        "dt_s": Param(5e-4, "the time step with step = 'fixed'; with 'adaptive' the first "
                            "step at most", gt=0.0),
        "cfl": Param(0.4, "C_cfl: dt <= C_cfl h / |v|max (advection)", gt=0.0, le=1.0),
        "force": Param(0.25, "C_force: dt <= C_force sqrt(h / |a|max), |a| the fluid's "
                             "largest acceleration in the last step (a step that applies a "
                             "force may limit dt by it with the same C_force)",
                       gt=0.0, le=1.0),
        "dt_max_s": Param(3e-3, "largest adaptive step (the step at rest; see "
                                "docs/method.md for why 3 ms)", gt=0.0),
        "dt_min_s": Param(1e-7, "an adaptive step below this stops the run with its cause",
                          gt=0.0),
        "growth": Param(1.25, "an adaptive step grows by at most this factor per step",
                        gt=1.0),
    },
    "physics": {
        "gravity_m_s2": Param([0.0, -9.81], "body force per unit mass (one entry per axis)",
                              list, length="dim"),
    },
    "particles": {
        "dim": Param(2, "spatial dimension", int, ge=2, le=3),
        "dx_m": Param(0.02, "initial particle spacing; mass, h and counts follow from it", gt=0.0),
        "h_over_dx": Param(1.3, "smoothing length over particle spacing", gt=0.0, le=3.0),
        "kernel": Param("cubic_spline", "smoothing kernel", str, choices=KERNEL_NAMES),
        "skin_over_dx": Param(0.3, "neighbour-search skin beyond the kernel support (Verlet "
                                           "list: rebuilt when particles may have crossed it)", gt=0.0),
        "reorder_every": Param(25, "sort fluid particles by cell every N steps (0 = never)",
                               int, ge=0),
    },
    "fluid": {
        "rho0_kg_m3": Param(1000.0, "reference density", gt=0.0),
        "initial_pressure": Param("hydrostatic", "initial pressure field of each block", str,
                                  choices=("hydrostatic", "zero")),
        "blocks": Param(REQUIRED, "rectangular blocks of fluid: [{lo_m = [...], hi_m = [...]}]",
                        list, item=dict),
    },
    "rheology": {
        "law": Param(REQUIRED, "apparent-viscosity law (see `sphframe plugins`)", str),
    },
    "scheme": {
        "name": Param("default", "a registered scheme (see `sphframe plugins`): its steps and "
                      "the parameter defaults they need", str),
        "steps": Param(None, "the step operators, in the order one time step runs them "
                       "(default: the named scheme's)", list, item=str),
    },
    "output": {
        "dir": Param("", "output folder (default results/<case.name>)", str),
        "interval_s": Param(0.05, "simulated time between frames", gt=0.0),
        "writers": Param([], "output writers (see `sphframe plugins`)", list, item=str),
        "log_every": Param(100, "write a statistics line to run.log every N steps", int, ge=1),
        "progress": Param(True, "progress bar when the terminal is interactive", bool),
        "gauge_interval_s": Param(0.01, "simulated time between gauge samples in gauges.nc "
                                        "(linearly interpolated between steps)", gt=0.0),
        "gauge_flush_every": Param(50, "gauge samples between syncs of gauges.nc to disk (a "
                                       "killed run keeps what was synced)", int, ge=1),
    },
    "periodic": {
        "x_m": Param([], "periodic along x: [lo, hi], the period's bounds [m]; a particle "
                         "leaving through one re-enters through the other (empty: not "
                         "periodic)", list),
        "y_m": Param([], "periodic along y (3-D only): [lo, hi] [m]", list),
    },
    "checkpoint": {
        "interval_s": Param(0.0, "simulated time between checkpoints (0: none by simulated "
                                 "time)", ge=0.0),
        "wall_interval_s": Param(600.0, "wall-clock time between checkpoints (0: none by wall "
                                        "time); a run also writes one when it ends", ge=0.0),
        "keep": Param(2, "how many of the newest checkpoints are kept", int, ge=1),
    },
    "run": {
        "threads": Param(0, "numba threads (0 = the cores idle when the run starts)", int,
                         ge=0),
        "max_steps": Param(0, "stop after this many steps (0 = no limit)", int, ge=0),
        "domain_margin_m": Param(0.5, "a fluid particle this far outside every boundary's "
                                      "interior has escaped and stops the run", gt=0.0),
        "memory_limit_gib": Param(0.0, "refuse cases needing more memory (0 = 80 % of RAM)",
                                  ge=0.0),
    },
}
PLUGIN_TABLES = ("boundaries", "steps", "writers", "gauges")
SECTIONS = tuple(CORE_SCHEMA) + PLUGIN_TABLES

BLOCK_SCHEMA = {
    "lo_m": Param(REQUIRED, "lower corner of the block", list, length="dim"),
    "hi_m": Param(REQUIRED, "upper corner of the block", list, length="dim"),
}


def read_toml(path) -> dict:
    """Parse a TOML case file; a missing file or a syntax error becomes a CaseError."""
    path = Path(path)
    if path.is_dir():
        raise CaseError(str(path), None, "is a folder, not a TOML case file")
    if not path.is_file():
        where = path.parent if str(path.parent) not in ("", ".") else None
        hint = (f" (the folder '{where}' does not exist either)"
                if where is not None and not where.is_dir() else "")
        raise CaseError(str(path), None, f"no such case file{hint}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise CaseError(str(path), None, f"not a UTF-8 text file: {e}") from None
    except OSError as e:
        raise CaseError(str(path), None, f"cannot read the case file: {e.strerror or e}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise CaseError(str(path), None, f"TOML syntax error: {e}") from None


def parse_value(text: str):
    """A command-line value: TOML syntax if it parses (numbers, lists, true), else a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


_PART = re.compile(r"^([^\[\]]+)((?:\[\d+\])*)$")


def split_key(dotted: str, src: str = "") -> list:
    """``fluid.blocks[0].hi_m`` -> ``["fluid", "blocks", 0, "hi_m"]``."""
    out: list = []
    for part in dotted.split("."):
        m = _PART.match(part.strip())
        if not m:
            raise CaseError(src, dotted, "malformed dotted key: expected names separated by '.', "
                                         "with optional list indices, e.g. fluid.blocks[0].hi_m")
        out.append(m.group(1))
        out.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return out


def apply_overrides(raw: dict, overrides: Mapping[str, Any], src: str) -> dict:
    """Set dotted keys (``output.interval_s``, ``fluid.blocks[0].hi_m``) in a copy of ``raw``.

    A value of ``None`` removes the key.
    """
    out = copy.deepcopy(raw)
    for dotted, value in overrides.items():
        parts = split_key(dotted, src)
        if parts[0] not in SECTIONS:
            raise CaseError(src, dotted, f"unknown section '{parts[0]}'{suggest(parts[0], SECTIONS)};"
                                         f" sections: {', '.join(SECTIONS)}")
        if len(parts) == 1 and value is not None and not isinstance(value, dict):
            raise CaseError(src, dotted, f"value {value!r} has the wrong type: a section is a "
                                         f"table; set one of its keys, e.g. {dotted}.<key>=...")
        node: Any = out
        path = ""
        for p, nxt in zip(parts[:-1], parts[1:]):
            path = f"{path}[{p}]" if isinstance(p, int) else (f"{path}.{p}" if path else p)
            if isinstance(p, int):
                if not isinstance(node, list) or p >= len(node):
                    n = len(node) if isinstance(node, list) else 0
                    raise CaseError(src, dotted, f"index {p} is out of range: '{path[:path.rindex('[')]}'"
                                                 f" has {n} entries")
                child = node[p]
            else:
                if p not in node or node[p] is None:
                    if isinstance(nxt, int):
                        raise CaseError(src, dotted, f"'{path}' is not set, so it has no entry "
                                                     f"[{nxt}]: set the whole list instead")
                    node[p] = {}
                child = node[p]
            if isinstance(nxt, int) and not isinstance(child, list):
                raise CaseError(src, dotted, f"'{path}' is not a list")
            if not isinstance(nxt, int) and not isinstance(child, dict):
                raise CaseError(src, dotted, f"'{path}' is not a table")
            node = child
        last = parts[-1]
        if isinstance(last, int):
            if last >= len(node):
                raise CaseError(src, dotted, f"index {last} is out of range: '{path}' has "
                                             f"{len(node)} entries")
        if value is None:           # the Python API's way to remove a key (TOML has no null)
            if isinstance(node, dict):
                node.pop(last, None)
            continue
        node[last] = value
    return out


def _validate_section(raw, name, spec, src, dim, choices=None):
    resolved = validate(raw.get(name), spec, src, name, dim, choices)
    for key, p in spec.items():
        if resolved[key] is REQUIRED:
            raise CaseError(src, f"{name}.{key}", f"missing; required: {p.describe()} ({p.doc})")
    return resolved


def resolve(raw: dict, plugins, src: str) -> dict:
    """Validate ``raw`` (a parsed case) against the core schema and the plugins' declarations.

    Returns the resolved case: every section present, every default filled in.
    """
    if not isinstance(raw, dict):
        raise CaseError(src, None, "a case must be a table")
    for name in raw:
        if name not in SECTIONS:
            raise CaseError(src, name, f"unknown section{suggest(name, SECTIONS)}; "
                                       f"sections: {', '.join(SECTIONS)}")
    _check_moved_keys(raw, plugins.operators, src)
    case: dict[str, Any] = {}
    case["particles"] = _validate_section(raw, "particles", CORE_SCHEMA["particles"], src, None)
    dim = case["particles"]["dim"]
    for name in ("case", "time", "physics", "fluid", "output", "periodic", "checkpoint", "run"):
        case[name] = _validate_section(raw, name, CORE_SCHEMA[name], src, dim)
    _check_name(case["case"]["name"], src)
    case["fluid"]["blocks"] = _validate_blocks(case["fluid"]["blocks"], src, dim)
    _check_blocks_fit(case, src)
    _check_support(case, src)
    _check_periodic(case, src)
    _check_threads(case, src)
    _check_fluid_count(case, src)

    ops = plugins.operators
    schemes = plugins.schemes
    case["scheme"], scheme, shared = _resolve_scheme(raw, ops, schemes, src, dim)
    case["steps"] = _plugin_tables(raw, "steps", ops, src, dim, case["scheme"]["steps"], plugins,
                                   defaults=scheme.step_params, shared=shared)

    if "rheology" in raw:
        laws = plugins.rheology
        table = raw["rheology"]
        if table is not None and not isinstance(table, dict):
            raise CaseError(src, "rheology", f"value {table!r} has the wrong type: expected a "
                                             "table ([rheology] with law = \"...\")")
        law_name = (table or {}).get("law", REQUIRED)
        head = _validate_section({"rheology": {"law": law_name}}, "rheology",
                                 CORE_SCHEMA["rheology"], src, dim, {"law": laws.names()})
        spec = {**CORE_SCHEMA["rheology"], **laws.get(head["law"]).params}
        case["rheology"] = _validate_section(raw, "rheology", spec, src, dim,
                                             {"law": laws.names()})
    case["boundaries"] = _plugin_tables(raw, "boundaries", plugins.boundaries, src, dim, None,
                                        plugins, defaults=scheme.boundary_params, typed=True)
    writers = plugins.writers
    seen = set()
    for n, w in enumerate(case["output"]["writers"]):
        kind = table_type(raw.get("writers"), w)
        if isinstance(kind, str) and kind not in writers and kind == w:
            raise CaseError(src, f"output.writers[{n}]", f"unknown writer {w!r}"
                            f"{suggest(w, writers.names())}; {_known(writers, plugins)} (or "
                            f"give [writers.{w}] a type)")
        if w in seen:
            raise CaseError(src, f"output.writers[{n}]", f"writer {w!r} is listed twice")
        seen.add(w)
    case["writers"] = _plugin_tables(raw, "writers", writers, src, dim,
                                     case["output"]["writers"], plugins, typed=True)
    case["gauges"] = _plugin_tables(raw, "gauges", plugins.gauges, src, dim, None, plugins,
                                    typed=True)
    if not case["output"]["dir"]:
        case["output"]["dir"] = str(Path("results") / case["case"]["name"])
    return case


def shared_params(ops, steps, src: str = "") -> dict:
    """The scheme-level values that the steps ``steps`` read: key -> (Param, the steps that
    declare it). Two steps that share a key must declare it alike."""
    out: dict = {}
    for name in steps:
        for key, p in getattr(ops.get(name), "shared_params", {}).items():
            if key in CORE_SCHEMA["scheme"]:
                raise CaseError(src, f"scheme.{key}", f"step '{name}' declares a shared "
                                f"value named like the scheme's own key '{key}'")
            if key in out and out[key][0] != p:
                raise CaseError(src, f"scheme.{key}", f"steps '{out[key][1][0]}' and '{name}' "
                                "declare this shared value differently")
            out.setdefault(key, (p, []))[1].append(name)
    return out


def _resolve_scheme(raw, ops, schemes, src, dim):
    """The ``[scheme]`` table: its name and steps, then the values shared by its steps (the
    named scheme's ``shared`` between the steps' declarations and the case file)."""
    table = raw.get("scheme")
    if table is not None and not isinstance(table, dict):
        raise CaseError(src, "scheme", f"value {table!r} has the wrong type: expected a table")
    table = dict(table or {})
    head = {k: table[k] for k in CORE_SCHEMA["scheme"] if k in table}
    resolved = _validate_section({"scheme": head}, "scheme", CORE_SCHEMA["scheme"], src, dim,
                                 {"steps": ops.names(), "name": schemes.names()})
    scheme = schemes.get(resolved["name"])
    if resolved["steps"] is None:
        resolved["steps"] = list(scheme.steps)
    if not resolved["steps"]:
        raise CaseError(src, "scheme.steps", "empty: list at least one step operator")
    shared = shared_params(ops, resolved["steps"], src)
    spec = {**CORE_SCHEMA["scheme"], **{k: v[0] for k, v in shared.items()}}
    layered = {**{k: v for k, v in scheme.shared.items() if k in shared}, **table}
    resolved = {**_validate_section({"scheme": layered}, "scheme", spec, src, dim,
                                    {"steps": ops.names(), "name": schemes.names()}),
                "steps": resolved["steps"]}
    return resolved, scheme, shared


def scheme_values(plugins, name: str) -> dict:
    """Every value the scheme ``name`` runs with, resolved as for a case file that sets
    nothing but ``scheme.name`` (plugin default <- scheme): ``{"steps": [(step, {key:
    (value, plugin default)})], "shared": {key: (value, plugin default, [steps])},
    "boundaries": {type: {key: (value, plugin default)}}}`` for the boundary types the scheme
    sets values of. A key whose value is :data:`REQUIRED` has no default."""
    ops = plugins.operators
    scheme = plugins.schemes.get(name)
    src = f"scheme '{name}'"

    def layered(spec, values, where):
        resolved = validate(values, spec, src, where, None)
        return {k: (resolved[k], p.default) for k, p in spec.items()}

    shared = shared_params(ops, scheme.steps, src)
    spec = {k: v[0] for k, v in shared.items()}
    values = layered(spec, {k: v for k, v in scheme.shared.items() if k in spec}, "scheme")
    out = {"shared": {k: (*values[k], shared[k][1]) for k in spec}, "steps": [],
           "boundaries": {}}
    for step in scheme.steps:
        out["steps"].append((step, layered(ops.get(step).params,
                                           scheme.step_params.get(step, {}), f"steps.{step}")))
    for btype, table in scheme.boundary_params.items():
        out["boundaries"][btype] = layered(plugins.boundaries.get(btype).params, table,
                                           f"boundaries.<{btype}>")
    return out


def _check_moved_keys(raw, ops, src) -> None:
    """Refuse a key that a step operator has moved (its class's ``moved_keys``: old dotted
    key -> the dotted key that holds the value now), naming where it went."""
    for name in ops.names():
        for old, new in getattr(ops.get(name), "moved_keys", {}).items():
            node = raw
            for part in old.split("."):
                node = node.get(part, _MISSING) if isinstance(node, dict) else _MISSING
            if node is not _MISSING:
                raise CaseError(src, old, f"this key is now {new}: set it there instead")


_MISSING = object()


def _known(registry, plugins) -> str:
    """'known: a, b' plus a hint when plugins were disabled."""
    names = registry.names()
    text = f"known: {', '.join(names)}" if names else f"no {registry.what} is registered"
    disabled = getattr(plugins, "disabled", None)
    if disabled:
        text += f" (plugins disabled by $SPHFRAME_DISABLE_PLUGINS: {', '.join(disabled)})"
    return text


_NAME = re.compile(r"\w[\w.-]*")


def _check_name(name: str, src: str) -> None:
    """A case name is one plain path component: it names results/<name>, nothing outside."""
    if not _NAME.fullmatch(name) or len(name) > 100:
        raise CaseError(src, "case.name", f"value {name!r} is not allowed: a case name is one "
                        "plain folder name of at most 100 letters, digits, '_', '-' and '.' "
                        "(not starting with '.'); to write elsewhere set output.dir or --out")


def _check_threads(case, src):
    import numba
    n, most = case["run"]["threads"], numba.config.NUMBA_NUM_THREADS
    if n > most:
        raise CaseError(src, "run.threads", f"value {n} is out of range: numba can use at most "
                                            f"{most} threads here (0 = all)")


def _check_fluid_count(case, src):
    """Refuse absurdly fine spacings early, in floating point (no integer overflow): the fluid
    blocks alone must fit in memory. The scheduler's check then adds the boundaries."""
    dx = case["particles"]["dx_m"]
    n = 0.0
    for b in case["fluid"]["blocks"]:
        per_block = 1.0
        for lo, hi in zip(b["lo_m"], b["hi_m"]):
            per_block *= max(1.0, (hi - lo) / dx)
        n += per_block
    need, limit = n * BYTES_PER_PARTICLE, memory_limit_bytes(case)
    if not need <= limit:
        if math.isfinite(need):
            count = f"{n:,.0f}" if n < 1e15 else f"{n:.3g}"
            gib = f"{need / 2**30:,.1f}" if need < 1e18 else f"{need / 2**30:.3g}"
            what = f"about {count} fluid particles needing about {gib} GiB"
        else:
            what = "more fluid particles than can be counted"
        raise CaseError(src, "particles.dx_m", f"value {dx!r} gives {what}; this machine allows "
                                               f"{limit / 2**30:.1f} GiB: use a larger dx_m")


def _validate_blocks(blocks, src, dim):
    out = []
    for n, b in enumerate(blocks):
        key = f"fluid.blocks[{n}]"
        blk = _validate_section({key: b}, key, BLOCK_SCHEMA, src, dim)
        for k in range(dim):
            if not blk["hi_m"][k] > blk["lo_m"][k]:
                raise CaseError(src, f"{key}.hi_m", f"value {blk['hi_m']} must exceed lo_m = "
                                                    f"{blk['lo_m']} on every axis")
        out.append(blk)
    if not out:
        raise CaseError(src, "fluid.blocks", "empty: give at least one block of fluid")
    return out


#: a block fits the spacing when each side holds a whole number of particles to this tolerance
FIT_TOL = 1e-6


def _fits(length: float, dx: float) -> bool:
    n = length / dx
    return n >= 1.0 - FIT_TOL and abs(n - round(n)) <= FIT_TOL * max(1.0, n)


def _shortest_fitting(dx: float, sides) -> str:
    """``dx`` with the fewest significant digits (at least 6) that still fits every side, so
    that the hint can be pasted back as it is."""
    for digits in range(6, 18):
        text = f"{dx:.{digits}g}"
        if all(_fits(s, float(text)) for _, _, s in sides):
            return text
    return repr(dx)


def _check_blocks_fit(case, src):
    """Refuse a spacing that does not fill every fluid block with whole particles: a stretched
    lattice would carry the wrong mass (rho0 dx^dim per particle)."""
    dx = case["particles"]["dx_m"]
    sides = [(n, k, b["hi_m"][k] - b["lo_m"][k]) for n, b in enumerate(case["fluid"]["blocks"])
             for k in range(case["particles"]["dim"])]
    bad = [(n, k, side) for n, k, side in sides if not _fits(side, dx)]
    if not bad:
        return
    n, k, side = bad[0]
    first = sides[0][2]
    fit = []
    if first / dx < 1e7:
        m0 = max(1, int(first / dx))
        for m in range(m0 + 200, max(0, m0 - 200), -1):
            cand = first / m
            if all(_fits(s, cand) for _, _, s in sides):
                fit.append(cand)
    near = [c for c in fit if c < dx][-2:] + [c for c in fit if c > dx][:2]
    hint = (f"; spacings near it that fit every block: "
            f"{', '.join(_shortest_fitting(c, sides) for c in near)}" if fit else
            "; no spacing near it fits every block: make the blocks' sides multiples of one "
            "spacing")
    raise CaseError(src, "particles.dx_m",
                    f"value {dx!r} does not fit fluid.blocks[{n}]: its side {side:g} m along "
                    f"axis {k} holds {side / dx:.4g} particles, not a whole number{hint}")


def periodic_bounds(case) -> list:
    """Per axis of a resolved case, the period's ``[lo, hi]`` [m], or None where the axis is
    not periodic (``[periodic] x_m``, ``y_m``)."""
    per = case.get("periodic", {})
    keys = ("x_m", "y_m")
    return [(list(per.get(keys[k]) or []) or None) if k < len(keys) else None
            for k in range(case["particles"]["dim"])]


def periods(case) -> list[float]:
    """The period along each axis [m] (0: not periodic) of a resolved case."""
    return [b[1] - b[0] if b else 0.0 for b in periodic_bounds(case)]


def _check_periodic(case, src):
    """A period is [lo, hi] along a leading axis, at least 3 search radii long, holding the
    fluid blocks."""
    pc, dim = case["particles"], case["particles"]["dim"]
    radius = (2.0 * pc["h_over_dx"] + pc["skin_over_dx"]) * pc["dx_m"]
    for k, key in enumerate(("x_m", "y_m")):
        bounds = case["periodic"][key]
        if not bounds:
            continue
        where = f"periodic.{key}"
        if k >= dim - 1:
            raise CaseError(src, where, f"value {bounds}: only the leading axes can be periodic "
                                        f"(x in 2-D; x and y in 3-D), not the vertical one")
        if len(bounds) != 2 or not bounds[1] > bounds[0]:
            raise CaseError(src, where, f"value {bounds}: expected [lo, hi] with hi > lo")
        if bounds[1] - bounds[0] < 3.0 * radius:
            raise CaseError(src, where, f"value {bounds}: the period {bounds[1] - bounds[0]:g} m "
                                        f"must be at least 3 search radii ({3 * radius:.6g} m "
                                        "at this dx_m and h_over_dx)")
        for n, b in enumerate(case["fluid"]["blocks"]):
            if b["lo_m"][k] < bounds[0] - 1e-9 or b["hi_m"][k] > bounds[1] + 1e-9:
                raise CaseError(src, f"fluid.blocks[{n}]", f"spans {b['lo_m'][k]:g} .. "
                                f"{b['hi_m'][k]:g} m along the periodic axis, outside "
                                f"{where} = {bounds}")


def _check_support(case, src):
    """The kernel must reach the nearest lattice neighbours, diagonal ones included: with a
    smaller h/dx a particle has no neighbours and the run is meaningless."""
    from .kernels import Kernel
    pc = case["particles"]
    kern = Kernel(pc["kernel"], pc["dim"], pc["h_over_dx"])
    least = math.sqrt(pc["dim"])           # the diagonal neighbour, in units of dx
    if not kern.support > least:
        need = least / (kern.support / pc["h_over_dx"])
        raise CaseError(src, "particles.h_over_dx",
                        f"value {pc['h_over_dx']!r} is out of range: the {pc['kernel']} kernel "
                        f"then reaches {kern.support:.3g} dx, not past the diagonal lattice "
                        f"neighbour at {least:.3g} dx; must be > {need:.3g}")


def table_type(tables, name: str) -> str:
    """The registered type a ``[section.<name>]`` table configures: its ``type`` key, or its
    name when it has none (``[boundaries.tank]`` is a tank)."""
    t = tables.get(name) if isinstance(tables, dict) else None
    return t.get("type", name) if isinstance(t, dict) else name


def _plugin_tables(raw, section, registry, src, dim, allowed_names, plugins=None, defaults=None,
                   typed=False, shared=None):
    """Validate ``[section.<name>]`` tables against the registered classes' ``params``;
    ``defaults`` (type -> table, from the scheme) lie between the plugin's and the case's.

    With ``typed`` (boundaries, writers) a table names its registered type with ``type``
    (default: the table's name), so one case may hold several of one type; the resolved table
    keeps ``type``. ``shared`` (from :func:`shared_params`): keys that belong in ``[scheme]``,
    refused here with a message saying so."""
    tables = raw.get(section)
    if tables is None:
        tables = {}
    if not isinstance(tables, dict):
        raise CaseError(src, section, f"value {tables!r} has the wrong type: expected a table of "
                                      f"tables ([{section}.<name>])")
    names = allowed_names if allowed_names is not None else list(tables)
    for name in tables:
        kind = table_type(tables, name) if typed else name
        key = f"{section}.{name}.type" if kind != name else f"{section}.{name}"
        if not isinstance(kind, str):
            raise CaseError(src, key, f"value {kind!r} has the wrong type: expected the name of "
                                      f"a {registry.what} ({_known(registry, plugins)})")
        if kind not in registry:
            hint = (f"; [{section}.<any name>] takes type = \"<{registry.what}>\""
                    if typed else "")
            raise CaseError(src, key, f"unknown {registry.what} {kind!r}"
                            f"{suggest(kind, registry.names())}; {_known(registry, plugins)}{hint}")
        if allowed_names is not None and name not in allowed_names:
            listed = "scheme.steps" if section == "steps" else "output.writers"
            raise CaseError(src, f"{section}.{name}", f"parameters for '{name}', which is not "
                            f"used: it is not listed in {listed} "
                            f"({', '.join(allowed_names) or 'empty'})")
        for key in (tables[name] if isinstance(tables[name], dict) else ()):
            if key in (shared or {}):
                raise CaseError(src, f"{section}.{name}.{key}", "a value the scheme's steps "
                                f"share ({', '.join(shared[key][1])}): set it once as "
                                f"scheme.{key}")
    out = {}
    for name in names:
        kind = table_type(tables, name) if typed else name
        cls = registry.get(kind)
        table = tables.get(name)
        layered = (defaults or {}).get(kind)
        if layered and (table is None or isinstance(table, dict)):
            table = {**layered, **(table or {})}
        spec = cls.params
        if typed:
            spec = {"type": Param(kind, f"the {registry.what} this table configures", str),
                    **cls.params}
        out[name] = _validate_section({f"{section}.{name}": table}, f"{section}.{name}",
                                      spec, src, dim)
    return out


# ---------------------------------------------------------------- writing the resolved case
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}


def toml_key(k) -> str:
    """A key as TOML writes it: bare where it may be, else a quoted string."""
    k = str(k)
    return k if _BARE_KEY.match(k) else _toml_str(k)


def _toml_str(v: str) -> str:
    out = []
    for ch in v:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(v) -> str:
    """A case value (bool, number, string, list, table) as TOML text: the one writer of case
    values, for resolved cases, override messages and sweep labels."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if v != v:
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, Path):
        return _toml_str(str(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        items = [f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items() if x is not None]
        return "{ " + ", ".join(items) + " }" if items else "{}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def to_toml(case: dict) -> str:
    """Serialise a resolved case (tables of scalars, lists and inline tables) as TOML.

    Keys whose value is ``None`` (a parameter left unset) are left out: reading the file back
    gives the same resolved case.
    """
    lines = ["# Resolved case: every default filled in. Re-run it with `sphframe run <this file>`.",
             ""]

    def emit(header, table):
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict) and v is not None}
        subs = {k: v for k, v in table.items() if isinstance(v, dict)}
        if header:
            lines.append(f"[{header}]")
            for k, v in scalars.items():
                lines.append(f"{toml_key(k)} = {toml_value(v)}")
            lines.append("")
        for k, v in subs.items():
            emit(f"{header}.{toml_key(k)}" if header else toml_key(k), v)

    top = {k: v for k, v in case.items() if not isinstance(v, dict)}
    if top:
        raise TypeError(f"a resolved case holds only tables; got {', '.join(map(str, top))}")
    emit("", case)
    return "\n".join(lines) + "\n"
