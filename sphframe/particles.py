"""The particle set: one struct-of-arrays container, float64, dimension-generic.

Layout invariant: fluid particles occupy ``[0, n_fluid)``, boundary particles follow, grouped by
kind (see :data:`KIND_NAMES`). Operators loop over index ranges, never over masks.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Particle kinds, as written to the ``kind`` output field.
FLUID = 0
WALL = 1    #: fixed wall particle: the pressure equation is solved on it
DUMMY = 2   #: outer wall layer filling the kernel support; pressure set by its boundary
KIND_NAMES = {FLUID: "fluid", WALL: "wall", DUMMY: "dummy"}

#: Core fields: name -> (components per particle: "dim", 1; dtype).
CORE_FIELDS = {
    "position": ("dim", np.float64),      # m
    "velocity": ("dim", np.float64),      # m/s
    "position_n": ("dim", np.float64),    # m, at the start of the step (t^n)
    "velocity_n": ("dim", np.float64),    # m/s, at t^n
    "density": (1, np.float64),           # kg/m^3
    "pressure": (1, np.float64),          # Pa
    "mass": (1, np.float64),              # kg (per unit length in 2-D: kg/m)
    "kind": (1, np.int32),
    "id": (1, np.int64),
}


class Particles:
    """Struct-of-arrays particle storage.

    Every field is a contiguous array with first axis = particle. Core fields are attributes
    (``p.position``); extra fields declared by plugins are items (``p["velocity_xsph"]``).
    ``n_fluid`` fluid particles come first; ``ranges[kind]`` gives ``(start, stop)`` per kind.
    """

    def __init__(self, dim: int, n: int, n_fluid: int):
        self.dim = int(dim)
        self.n = int(n)
        self.n_fluid = int(n_fluid)
        self.fields: dict[str, np.ndarray] = {}
        self.ranges: dict[int, tuple[int, int]] = {FLUID: (0, n_fluid)}
        for name, (comp, dtype) in CORE_FIELDS.items():
            self.declare(name, comp, dtype)

    def declare(self, name: str, components=1, dtype=np.float64) -> np.ndarray:
        """Add (or return the existing) field ``name``.

        ``components`` is 1 (scalar), ``"dim"`` (vector), ``"dim2"`` (tensor) or an int.

        A second declaration with another shape is an error: two plugins disagree on a field.
        """
        if components == 1:
            shape = (self.n,)
        elif components == "dim":
            shape = (self.n, self.dim)
        elif components == "dim2":  # a dim x dim tensor per particle
            shape = (self.n, self.dim, self.dim)
        else:
            shape = (self.n, int(components))
        if name in self.fields:
            arr = self.fields[name]
            if arr.shape != shape or arr.dtype != dtype:
                raise ValueError(f"field {name!r} already declared with shape {arr.shape}, "
                                 f"dtype {arr.dtype}; now asked for {shape}, {np.dtype(dtype)}")
            return arr
        arr = np.zeros(shape, dtype=dtype)
        self.fields[name] = arr
        return arr

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.fields[name]
        except KeyError:
            raise KeyError(f"no particle field {name!r}; declared: {', '.join(self.fields)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.fields

    def __getattr__(self, name: str) -> np.ndarray:
        fields = self.__dict__.get("fields")
        if fields is not None and name in CORE_FIELDS:
            return fields[name]
        raise AttributeError(name)

    def count(self, kind: int) -> int:
        """Number of particles of ``kind``."""
        a, b = self.ranges.get(kind, (0, 0))
        return b - a

    def permute_fluid(self, order: np.ndarray, scratch: dict) -> None:
        """Reorder the fluid block by ``order`` (indices into [0, n_fluid)) in every field.

        ``scratch`` holds one preallocated buffer per field shape, so this allocates nothing.
        """
        nf = self.n_fluid
        for name, arr in self.fields.items():
            key = (arr.shape[1:], arr.dtype.str)
            buf = scratch.get(key)
            if buf is None:
                buf = scratch[key] = np.empty((nf,) + arr.shape[1:], dtype=arr.dtype)
            flat = arr.reshape(arr.shape[0], -1)
            _gather_rows(flat, order, buf.reshape(nf, -1))
            flat[:nf] = buf.reshape(nf, -1)

    def copy(self) -> "Particles":
        """A deep copy (for results handed to the user)."""
        out = Particles.__new__(Particles)
        out.__dict__.update({k: v for k, v in self.__dict__.items() if k != "fields"})
        out.ranges = dict(self.ranges)
        out.fields = {k: v.copy() for k, v in self.fields.items()}
        return out


@njit(cache=True)
def _gather_rows(src, order, dst):
    for i in range(order.shape[0]):
        for k in range(src.shape[1]):
            dst[i, k] = src[order[i], k]


def concatenate(dim: int, blocks: list[dict]) -> Particles:
    """Build a :class:`Particles` set from blocks ``{"kind", "position", "mass", ...}``.

    Blocks are ordered by kind (fluid first); ``id`` is assigned in that order. Each block
    dict gets ``"_start"``, the index of its first particle in the set.
    """
    blocks = sorted(blocks, key=lambda b: int(b["kind"]))
    n = sum(len(b["position"]) for b in blocks)
    n_fluid = sum(len(b["position"]) for b in blocks if b["kind"] == FLUID)
    p = Particles(dim, n, n_fluid)
    start = 0
    for b in blocks:
        m = len(b["position"])
        sl = slice(start, start + m)
        for name, value in b.items():
            if name.startswith("_"):
                continue
            if name == "kind":
                p.kind[sl] = value
            else:
                if name not in p.fields:
                    p.declare(name, 1 if np.ndim(value) == 1 else np.shape(value)[1])
                p[name][sl] = value
        a, _ = p.ranges.get(b["kind"], (start, start))
        p.ranges[int(b["kind"])] = (min(a, start), start + m)
        b["_start"] = start
        start += m
    p.id[:] = np.arange(n)
    return p
