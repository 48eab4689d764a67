"""A numba cache that never runs old code: kernels are stamped with their whole source tree.

numba's on-disk cache (``@njit(cache=True)``) checks only the source file that defines a kernel
(its modification time and size). A kernel that calls, or inlines, a kernel from another file
keeps that callee's machine code in its own cache entry, so after the callee's file changes
the caller still loads the old code (numba's documented limitation, "Cache invalidation").
In sphframe that is the rule, not the exception: ``projection._assemble_gradient_rows``
inlines ``operators._tensor``, every solver calls :mod:`sphframe.linalg`.

This module puts a *source-tree digest* into the stamp that numba stores with each cached
kernel and compares on load. Every ``.py`` file of a guarded tree takes part, by content, so
any change in a tree invalidates every kernel of that tree and of the trees that depend on it,
and they are compiled afresh (about a minute for the default scheme's kernels, once). Two kinds
of trees:

* the *core*: the ``sphframe`` package and the plugins that ship with it (the ``sphframe``
  entry-point group's packages from the ``sphframe`` distribution). A change in it invalidates
  every guarded kernel, because any plugin may call the core's kernels;
* each *plugin* package found through the entry-point group from another distribution, and
  any folder passed to :func:`guard`: its kernels are stamped with the core's digest and its
  own, so editing a user's plugin recompiles that plugin's kernels only.

The stamp is the locator's ``get_source_stamp``, which numba documents as "any picklable
object"; the locator itself is numba's own (in-tree ``__pycache__``, ``NUMBA_CACHE_DIR``, ...),
so caches stay where numba puts them. Where a user sets ``NUMBA_CACHE_LOCATOR_CLASSES``, numba
uses those locators instead and this guard is off.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import os
from pathlib import Path

from numba.core import caching as _caching

#: folder -> the digest that kernels defined under it carry (the core's, plus its own)
_ROOTS: dict[str, str] = {}
_CORE_DIGEST = ""


def tree_digest(roots) -> str:
    """SHA-256 (hex) of every ``.py`` file under the given folders or files, by relative path
    and content, in a fixed order: equal for equal trees on any machine."""
    h = hashlib.sha256()
    for root in sorted(str(r) for r in roots):
        base = Path(root)
        files = [base] if base.is_file() else sorted(base.rglob("*.py"))
        for f in files:
            if "__pycache__" in f.parts:
                continue
            h.update(str(f.relative_to(base.parent)).encode())
            h.update(b"\0")
            h.update(f.read_bytes())
            h.update(b"\0")
    return h.hexdigest()


def _package_root(module: str) -> str | None:
    """The folder of a top-level package (or the file of a module), without importing it."""
    try:
        spec = importlib.util.find_spec(module.split(".")[0])
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    if spec.submodule_search_locations:
        return os.path.realpath(list(spec.submodule_search_locations)[0])
    return os.path.realpath(spec.origin) if spec.origin else None


def _entry_point_roots():
    """(core plugin roots, other plugin roots) of the ``sphframe`` entry-point group."""
    core, other = [], []
    for ep in importlib.metadata.entry_points(group="sphframe"):
        root = _package_root(ep.module)
        if root is None:
            continue
        dist = getattr(ep, "dist", None)
        (core if dist is not None and dist.name == "sphframe" else other).append(root)
    return sorted(set(core)), sorted(set(other) - set(core))


def _owner(py_file: str) -> str | None:
    """The guarded folder that holds a source file (the innermost one), if any."""
    path = os.path.realpath(py_file)
    best = None
    for root in _ROOTS:
        if path == root or path.startswith(root + os.sep):
            if best is None or len(root) > len(best):
                best = root
    return best


class TreeStampedLocator(_caching._CacheLocator):
    """numba's own locator for a kernel, with the kernel's source-tree digest in its stamp."""

    def __init__(self, inner, digest):
        self._inner = inner
        self._digest = digest

    def __getattr__(self, name):
        # numba reads private attributes of its locator in places (``_py_file`` when it warns
        # that a kernel cannot be cached): everything not overridden is the inner locator's
        return getattr(self.__dict__["_inner"], name)

    def ensure_cache_path(self):
        self._inner.ensure_cache_path()

    def get_cache_path(self):
        return self._inner.get_cache_path()

    def get_source_stamp(self):
        return (self._inner.get_source_stamp(), self._digest)

    def get_disambiguator(self):
        return self._inner.get_disambiguator()

    @classmethod
    def from_function(cls, py_func, py_file):
        root = _owner(py_file)
        if root is None:
            return None
        for other in _standard_locators():
            inner = other.from_function(py_func, py_file)
            if inner is not None:
                return cls(inner, _ROOTS[root])
        return None


def _impl_class():
    return getattr(_caching, "CacheImpl", None) or getattr(_caching, "_CacheImpl")


def _standard_locators():
    return [c for c in _impl_class()._locator_classes if c is not TreeStampedLocator]


def guard(root) -> str:
    """Stamp the kernels defined under ``root`` (a package folder or a module file) with the
    core's digest and the digest of ``root``'s own tree. Call it before the kernels are
    defined (at the top of the package's ``__init__``). Returns the digest."""
    path = os.path.realpath(str(root))
    digest = hashlib.sha256((_CORE_DIGEST + tree_digest([path])).encode()).hexdigest()
    _ROOTS[path] = digest
    return digest


def install() -> str:
    """Guard the core and every plugin of the entry-point group; idempotent. Called by
    ``import sphframe`` before any kernel is defined. Returns the core's digest."""
    global _CORE_DIGEST
    if _CORE_DIGEST:
        return _CORE_DIGEST
    core, other = _entry_point_roots()
    here = os.path.realpath(str(Path(__file__).parent))
    core = sorted(set(core) | {here})
    _CORE_DIGEST = tree_digest(core)
    for root in core:
        _ROOTS[root] = _CORE_DIGEST
    for root in other:
        guard(root)
    classes = _impl_class()._locator_classes
    if TreeStampedLocator not in classes:
        classes.insert(0, TreeStampedLocator)
    return _CORE_DIGEST
