"""The core knows no physics law and no scheme by name (issue #32).

Every module of the ``sphframe`` package is parsed (not imported) and its names and strings are
checked against a deny list: the standard plugins (``sphframe_isph``, ``sphframe_rheology``,
``sphframe_walls`` ...) own the laws, the steps and the boundary conditions, and the core must
work the same with none of them. Docstrings and comments may cite them (a convention's source);
code may not, and neither may error messages or case keys.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CORE = ROOT / "sphframe"

#: what no name (module, function, class, argument, attribute, variable, import) and no string
#: of the core may contain, case-insensitive, CamelCase read as snake_case: rheology laws, the
#: ISPH scheme's step names and its discretisations, its boundary conditions
DENY = (
    # laws
    "newtonian", "bingham", "herschel", "bulkley", "casson", "carreau", "power_law",
    "cross_law",
    # the discretisations of the ISPH scheme
    "shao_lo", "morris", "xsph", "laplacian", "pair_viscosity", "viscous_pair", "sbp",
    # its step operators
    "body_force", "move_intermediate", "continuity_step", "pressure_explicit",
    "pressure_projection", "pressure_correction", "move_final", "startup_damping",
    "damping_zone",
    # what its steps need from a boundary
    "pressure_map", "update_pressure", "wall_distance",
)
#: strings that may not be a whole string constant of the core (case keys): C_visc was the
#: core's ``time.viscous``, now the viscosity step's ``dt_coefficient``
DENY_KEYS = {"viscous"}
#: plugin packages, which the core must not import
PLUGIN_PACKAGE = re.compile(r"^sphframe_\w+")


def _snake(name: str) -> str:
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name).lower()


def _bundled_case_names() -> set[str]:
    """The names of the bundled cases (cases/*.toml): data, not laws (``bingham_slump``)."""
    return {p.stem for p in (ROOT / "cases").glob("*.toml")}


def _docstrings(tree) -> set[int]:
    """ids of the string constants that are docstrings (module, class, function)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                out.add(id(body[0].value))
    return out


def _names_and_strings(tree):
    """(line, kind, text) of every name and non-docstring string constant in ``tree``."""
    docs = _docstrings(tree)
    for node in ast.walk(tree):
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.Name):
            yield line, "name", node.id
        elif isinstance(node, ast.Attribute):
            yield line, "attribute", node.attr
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            yield line, "definition", node.name
        elif isinstance(node, ast.arg):
            yield line, "argument", node.arg
        elif isinstance(node, ast.keyword) and node.arg:
            yield line, "keyword", node.arg
        elif isinstance(node, ast.alias):
            yield line, "import", node.name
            if node.asname:
                yield line, "import", node.asname
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield line, "import", node.module
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and id(node) not in docs:
            yield line, "string", node.value


def violations(source: str, where: str, cases: set[str] | None = None) -> list[str]:
    """What in one module's ``source`` breaks the rule, as ``'where:line: kind 'text' ...'``."""
    cases = _bundled_case_names() if cases is None else cases
    found = []
    for line, kind, text in _names_and_strings(ast.parse(source)):
        if kind == "import" and PLUGIN_PACKAGE.match(text):
            found.append(f"{where}:{line}: imports the plugin package {text!r}")
            continue
        if kind == "string" and text.strip() in DENY_KEYS:
            found.append(f"{where}:{line}: string {text!r} is a physics case key")
            continue
        checked = _snake(text) if kind != "string" else text.lower()
        if kind == "string":
            for case in cases:   # a bundled case's name is data (``bingham_slump``)
                checked = checked.replace(case, "")
        for word in DENY:
            if word in checked:
                found.append(f"{where}:{line}: {kind} {text!r} names {word!r}")
    return found


def _modules():
    return sorted(CORE.rglob("*.py"))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_core_module_names_no_physics_law_and_no_scheme_step(path):
    found = violations(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))
    assert not found, "the core must stay generic (issue #32):\n" + "\n".join(found)


def test_the_check_catches_what_the_core_used_to_hold():
    # a few lines as the core held them before issue #32: each must be caught
    old = '''
from sphframe_isph import steps
@njit
def _shao_lo_coefficient(mj, rho_i, rho_j, f, r0, r1, r2, eta2):
    pass
def viscous_laplacian(pairs, mass, rho, v, eta, eta2, wall_distance, mirror_max):
    pass
class PressureMap:
    pass
CORE_SCHEMA = {"time": {"viscous": Param(0.125, "C_visc")}}
x = operators.xsph_velocity
'''
    found = violations(old, "old", cases=set())
    assert len(found) >= 6
    for needle in ("sphframe_isph", "shao_lo", "laplacian", "wall_distance", "pressure_map",
                   "'viscous'", "xsph"):
        assert any(needle in f for f in found), needle
    # and a bundled case's name or a docstring citing a law is no violation
    assert violations('"""After Morris et al. (1997)."""\nCASES = ["bingham_slump"]\n', "ok",
                      cases={"bingham_slump"}) == []
