"""Case files: TOML, one schema, layered configuration (defaults <- case file <- overrides).

The core sections are declared here; the tables of plugins (``[rheology]``, ``[boundaries.X]``,
``[steps.X]``, ``[writers.X]``) are validated against the parameters the plugin declares.
Every error is a :class:`CaseError` naming the file, the dotted key, the value and what is
allowed.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any, Mapping

from .errors import CaseError
from .kernels import KERNEL_NAMES
from .params import Param, coerce, suggest, validate

REQUIRED = object()

CORE_SCHEMA: dict[str, dict[str, Param]] = {
    "case": {
        "name": Param("case", "short name; the default output folder is results/<name>", str),
        "description": Param("", "one line shown by `sphframe cases`", str),
    },
    "time": {
        "end_s": Param(1.0, "simulated end time", ge=0.0),
        "dt_s": Param(5e-4, "time step (fixed)", gt=0.0),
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
        "skin_over_dx": Param(0.5, "neighbour-search skin beyond the kernel support", ge=0.0),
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
        "steps": Param(REQUIRED, "the step operators, in the order one time step runs them",
                       list, item=str),
    },
    "output": {
        "dir": Param("", "output folder (default results/<case.name>)", str),
        "interval_s": Param(0.05, "simulated time between frames", gt=0.0),
        "writers": Param([], "output writers (see `sphframe plugins`)", list, item=str),
        "log_every": Param(100, "write a statistics line to run.log every N steps", int, ge=1),
        "progress": Param(True, "progress bar when the terminal is interactive", bool),
    },
    "run": {
        "threads": Param(0, "numba threads (0 = all cores)", int, ge=0),
        "max_steps": Param(0, "stop after this many steps (0 = no limit)", int, ge=0),
        "domain_margin_m": Param(0.5, "a fluid particle this far outside every boundary's "
                                      "interior has escaped and stops the run", gt=0.0),
        "memory_limit_gib": Param(0.0, "refuse cases needing more memory (0 = 80 % of RAM)",
                                  ge=0.0),
    },
}
PLUGIN_TABLES = ("boundaries", "steps", "writers")
SECTIONS = tuple(CORE_SCHEMA) + PLUGIN_TABLES

BLOCK_SCHEMA = {
    "lo_m": Param(REQUIRED, "lower corner of the block", list, length="dim"),
    "hi_m": Param(REQUIRED, "upper corner of the block", list, length="dim"),
}


def read_toml(path) -> dict:
    """Parse a TOML case file; a missing file or a syntax error becomes a CaseError."""
    path = Path(path)
    if not path.is_file():
        raise CaseError(str(path), None, "no such case file")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise CaseError(str(path), None, f"TOML syntax error: {e}") from None
    except UnicodeDecodeError as e:
        raise CaseError(str(path), None, f"not a text file: {e}") from None


def parse_value(text: str):
    """A command-line value: TOML syntax if it parses (numbers, lists, true), else a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(raw: dict, overrides: Mapping[str, Any], src: str) -> dict:
    """Set dotted keys (``output.interval_s``) in a copy of ``raw``."""
    out = copy.deepcopy(raw)
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        if not all(parts):
            raise CaseError(src, dotted, "malformed dotted key")
        if parts[0] not in SECTIONS:
            raise CaseError(src, dotted, f"unknown section '{parts[0]}'{suggest(parts[0], SECTIONS)};"
                                         f" sections: {', '.join(SECTIONS)}")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise CaseError(src, dotted, f"'{p}' is not a table")
        node[parts[-1]] = value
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
    case: dict[str, Any] = {}
    case["particles"] = _validate_section(raw, "particles", CORE_SCHEMA["particles"], src, None)
    dim = case["particles"]["dim"]
    for name in ("case", "time", "physics", "fluid", "output", "run"):
        case[name] = _validate_section(raw, name, CORE_SCHEMA[name], src, dim)
    case["fluid"]["blocks"] = _validate_blocks(case["fluid"]["blocks"], src, dim)

    ops = plugins.operators
    case["scheme"] = _validate_section(raw, "scheme", CORE_SCHEMA["scheme"], src, dim,
                                       {"steps": ops.names()})
    if not case["scheme"]["steps"]:
        raise CaseError(src, "scheme.steps", "empty: list at least one step operator")
    case["steps"] = _plugin_tables(raw, "steps", ops, src, dim, case["scheme"]["steps"])

    if "rheology" in raw:
        laws = plugins.rheology
        law_name = (raw["rheology"] or {}).get("law", REQUIRED)
        head = _validate_section({"rheology": {"law": law_name}}, "rheology",
                                 CORE_SCHEMA["rheology"], src, dim, {"law": laws.names()})
        spec = {**CORE_SCHEMA["rheology"], **laws.get(head["law"]).params}
        case["rheology"] = _validate_section(raw, "rheology", spec, src, dim,
                                             {"law": laws.names()})
    case["boundaries"] = _plugin_tables(raw, "boundaries", plugins.boundaries, src, dim, None)
    for w in case["output"]["writers"]:
        if w not in plugins.writers:
            raise CaseError(src, "output.writers", f"unknown writer {w!r}"
                            f"{suggest(w, plugins.writers.names())}; known: "
                            f"{', '.join(plugins.writers.names())}")
    case["writers"] = _plugin_tables(raw, "writers", plugins.writers, src, dim,
                                     case["output"]["writers"])
    if not case["output"]["dir"]:
        case["output"]["dir"] = str(Path("results") / case["case"]["name"])
    return case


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


def _plugin_tables(raw, section, registry, src, dim, allowed_names):
    """Validate ``[section.<name>]`` tables against the registered classes' ``params``."""
    tables = raw.get(section) or {}
    if not isinstance(tables, dict):
        raise CaseError(src, section, f"expected a table of tables, got {tables!r}")
    names = allowed_names if allowed_names is not None else list(tables)
    for name in tables:
        if name not in registry:
            raise CaseError(src, f"{section}.{name}", f"unknown {registry.kind[:-1] if registry.kind.endswith('s') else registry.kind} "
                            f"{suggest(name, registry.names())}; known: {', '.join(registry.names())}")
        if allowed_names is not None and name not in allowed_names:
            raise CaseError(src, f"{section}.{name}", f"parameters for '{name}', which is not "
                            f"used (not listed in {'scheme.steps' if section == 'steps' else 'output.writers'})")
    out = {}
    for name in names:
        cls = registry.get(name)
        out[name] = _validate_section({f"{section}.{name}": tables.get(name)}, f"{section}.{name}",
                                      cls.params, src, dim)
    return out


# ---------------------------------------------------------------- writing the resolved case
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int,)):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf") if v == v else "nan"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def to_toml(case: dict) -> str:
    """Serialise a resolved case (tables of scalars, lists and inline tables) as TOML."""
    lines = ["# Resolved case: every default filled in. Re-run it with `sphframe run <this file>`.",
             ""]

    def emit(prefix, table):
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict) or prefix == ""}
        subs = {k: v for k, v in table.items() if isinstance(v, dict) and prefix != ""}
        if prefix:
            lines.append(f"[{prefix}]")
            for k, v in scalars.items():
                lines.append(f"{k} = {_toml_value(v)}")
            lines.append("")
        for k, v in (subs if prefix else table).items():
            emit(f"{prefix}.{k}" if prefix else k, v)

    emit("", case)
    return "\n".join(lines) + "\n"
