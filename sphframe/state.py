"""The run state: everything a time step reads from the steps before it, in one object.

A :class:`RunState` holds the particles, the time, the step count, the last step size and
its statistics, the neighbour list (whose bookkeeping decides when it is rebuilt) and every
stateful plugin (whose ``state_dict()`` it saves). It is what a checkpoint stores
(:meth:`RunState.capture`), what a resumed run restores (:meth:`RunState.restore`) and what
the roll-back after a failed step returns to (:class:`Snapshot`). Nothing else carries from
one step to the next: a run restored from it continues bit for bit as the original would
have.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .particles import Particles


class StateMismatch(Exception):
    """A saved state does not fit this run (another case, another particle count)."""

#: Fields that never change during a run: a roll-back need not copy them.
CONSTANT_FIELDS = ("mass", "kind")


@dataclass
class RunState:
    """The state of a run between two steps.

    ``particles`` the particle set; ``t_s`` simulated time [s]; ``step`` steps completed;
    ``dt_s`` the last step [s] (the adaptive step grows from it); ``dt_limit`` the name of the
    limit that set it; ``stats`` the health numbers of the last step (``vmax`` [m/s],
    ``amax`` [m/s^2], ``rho_min``/``rho_max`` [kg/m^3]); ``reordered_at`` the step of the last
    sort of the fluid by cell; ``corrected`` how many times a boundary put fluid back so far;
    ``neighbours`` the :class:`~sphframe.neighbours.NeighbourList`; ``plugins`` every plugin
    with a ``state_dict()``, by key (``steps.<name>``, ``boundaries.<name>``,
    ``writers.<name>``).
    """

    particles: Particles
    neighbours: Any = None
    plugins: dict = field(default_factory=dict)
    t_s: float = 0.0
    step: int = 0
    dt_s: float = 0.0
    dt_limit: str = ""
    stats: dict = field(default_factory=dict)
    reordered_at: int = -10 ** 9
    corrected: int = 0

    SCALARS = ("t_s", "step", "dt_s", "dt_limit", "stats", "reordered_at", "corrected")

    def scalars(self) -> dict:
        """The state besides the particle fields, as JSON-ready values."""
        return {k: getattr(self, k) for k in self.SCALARS}

    def set_scalars(self, values: dict) -> None:
        for k in self.SCALARS:
            setattr(self, k, values[k])

    def capture(self) -> tuple[dict, dict]:
        """The whole state as ``(arrays, meta)``: ``arrays`` maps names to numpy arrays
        (``particles/<field>``, ``neighbours/at_build``, ``plugins/<key>/<name>``), ``meta``
        holds JSON values (the scalars, the neighbour bookkeeping, the plugins' other
        values). What :mod:`sphframe.checkpoint` writes."""
        arrays = {f"particles/{k}": v for k, v in self.particles.fields.items()}
        nbrs = self.neighbours
        arrays["neighbours/at_build"] = nbrs.at_build
        plugins = {}
        for key, obj in self.plugins.items():
            saved = obj.state_dict()
            for name, value in saved.items():
                if isinstance(value, np.ndarray):
                    arrays[f"plugins/{key}/{name}"] = value
            plugins[key] = {k: v for k, v in saved.items() if not isinstance(v, np.ndarray)}
        meta = {"state": self.scalars(), "plugins": plugins,
                "neighbours": {"builds": nbrs.builds, "width": int(nbrs.index.shape[1])}}
        return arrays, meta

    def restore(self, arrays: dict, meta: dict) -> None:
        """Load what :meth:`capture` gave, in a run set up from the same case: the particle
        fields, the scalars, the neighbour table (rebuilt at the positions it was built at,
        which gives the same table) and every plugin's state."""
        p = self.particles
        for k, arr in p.fields.items():
            saved = arrays.get(f"particles/{k}")
            if saved is None or saved.shape != arr.shape:
                found = "missing" if saved is None else f"of shape {saved.shape}"
                raise StateMismatch(f"field {k!r} is {found}, the run has {arr.shape}")
            arr[...] = saved
        self.set_scalars(meta["state"])
        nbrs = self.neighbours
        width = meta["neighbours"]["width"]
        if width != nbrs.index.shape[1]:
            nbrs.index = np.zeros((p.n, width), dtype=np.int32)
        nbrs.build(np.ascontiguousarray(arrays["neighbours/at_build"]))
        nbrs.builds = meta["neighbours"]["builds"]
        for key, obj in self.plugins.items():
            prefix = f"plugins/{key}/"
            saved = dict(meta["plugins"].get(key, {}))
            saved.update({k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)})
            obj.load_state_dict(saved)


class Snapshot:
    """A copy of a :class:`RunState` in buffers allocated once, for the roll-back after a
    step that failed: :meth:`take` before the step, :meth:`restore` after it went bad, so the
    last good frame holds the state before the step in every field."""

    def __init__(self, state: RunState):
        p = state.particles
        self.fields = {k: np.empty_like(v) for k, v in p.fields.items()
                       if k not in CONSTANT_FIELDS}
        self.scalars = {}

    def take(self, state: RunState) -> None:
        p = state.particles
        for k, buf in self.fields.items():
            buf[...] = p.fields[k]
        self.scalars = {**state.scalars(), "stats": dict(state.stats)}

    def restore(self, state: RunState) -> None:
        p = state.particles
        for k, buf in self.fields.items():
            p.fields[k][...] = buf
        state.set_scalars(self.scalars)
