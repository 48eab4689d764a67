"""A plugin for the benches: records the fluid front, x_max + dx/2 [m], after every step."""

from __future__ import annotations

import math

import sphframe


class Front:
    """``t`` [s] and ``x`` [m]: the time and the front position after each step."""

    def __init__(self):
        self.t, self.x = [], []

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        p = sim.particles
        self.t.append(sim.t)
        self.x.append(float(p.position[: p.n_fluid, 0].max()) + 0.5 * sim.ctx.dx_m)

    def reaches(self, x_m: float) -> float:
        """The first recorded time [s] at which the front is at or beyond ``x_m`` [m] (nan if
        it never is)."""
        return next((t for t, x in zip(self.t, self.x) if x >= x_m), math.nan)
