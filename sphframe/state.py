"""The run state: everything a time step reads from the steps before it, in one object.

A :class:`RunState` holds the particles, the time, the step count, the last step size and
its statistics, and the neighbour list's bookkeeping. Together with every plugin's
``state_dict()`` it is what a checkpoint stores, what a resumed run restores and what the
roll-back after a failed step returns to (:class:`Snapshot`). Nothing else carries from one
step to the next: a run restored from it continues bit for bit as the original would have.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .particles import Particles

#: Fields that never change during a run: a roll-back need not copy them.
CONSTANT_FIELDS = ("mass", "kind")


@dataclass
class RunState:
    """The state of a run between two steps.

    ``particles`` the particle set; ``t_s`` simulated time [s]; ``step`` steps completed;
    ``dt_s`` the last step [s] (the adaptive step grows from it); ``dt_limit`` the name of the
    limit that set it; ``stats`` the health numbers of the last step (``vmax`` [m/s],
    ``amax`` [m/s^2], ``rho_min``/``rho_max`` [kg/m^3]); ``reordered_at`` the step of the last
    sort of the fluid by cell; ``corrected`` how many times a boundary put fluid back so far.
    """

    particles: Particles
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
