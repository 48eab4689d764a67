"""sphframe_sponge: a damping zone ("sponge layer") as a sphframe step operator.

Inside the vertical strip ``x0_m <= x <= x1_m`` the velocity of every fluid particle decays at
the rate ``rate_1_s``: the step solves dv/dt = -rate v exactly over one time step,

    v  <-  v exp(-rate_1_s dt),

so it is stable for any rate and any dt. Outside the strip nothing changes. A sponge at the
far end of a tank absorbs waves and surges that would otherwise reflect off the wall.

Use it as an installed package (``sphframe_sponge/__init__.py`` holding this file, with the
entry point ``sponge = "sphframe_sponge"`` in the group ``[project.entry-points.sphframe]``)
or pass the module directly: ``sphframe.run(case, plugins=[this_module], ...)``.

In a case file::

    [scheme]
    steps = ["body_force", "viscosity", "move_intermediate", "continuity",
             "pressure_explicit", "pressure_correction", "xsph", "move_final", "sponge"]

    [steps.sponge]
    x0_m = 1.5
    x1_m = 2.0
    rate_1_s = 20.0
"""

from __future__ import annotations

import math

from numba import njit, prange

from sphframe import FLUID, CaseError, Operator, Param, hookimpl


@njit(cache=True, parallel=True)
def damp_strip(pos, vel, x0, x1, factor, i0, i1):
    """``vel[i, :] *= factor`` for the particles i in [i0, i1) with x0 <= pos[i, 0] <= x1.

    Returns how many particles were damped.
    """
    dim = vel.shape[1]
    damped = 0
    for i in prange(i0, i1):
        if pos[i, 0] >= x0 and pos[i, 0] <= x1:
            for k in range(dim):
                vel[i, k] *= factor
            damped += 1
    return damped


class Sponge(Operator):
    """Damping zone: fluid velocities inside x0_m <= x <= x1_m decay as exp(-rate_1_s t)."""

    reads = ("position", "velocity")
    writes = ("velocity",)
    params = {
        "x0_m": Param(None, "left edge of the damping strip [m] (required)"),
        "x1_m": Param(None, "right edge of the damping strip [m] (required, > x0_m)"),
        "rate_1_s": Param(10.0, "damping rate: velocities fall by exp(-rate_1_s dt) each "
                                "step [1/s]", ge=0.0),
    }

    def __init__(self, *, params, ctx):
        super().__init__(params=params, ctx=ctx)
        key = "steps.sponge"
        for edge in ("x0_m", "x1_m"):
            if params[edge] is None:
                raise CaseError(ctx.source, f"{key}.{edge}",
                                f"missing; required: a number [m] ({self.params[edge].doc})")
        if not params["x1_m"] > params["x0_m"]:
            raise CaseError(ctx.source, f"{key}.x1_m", f"value {params['x1_m']!r} must exceed "
                                                       f"x0_m = {params['x0_m']!r}")
        self.damped = 0         # particles damped in the last call (for diagnostics)

    def __call__(self, p, nbrs, dt):
        a, b = p.ranges[FLUID]
        factor = math.exp(-self.p["rate_1_s"] * dt)
        self.damped = damp_strip(p.position, p.velocity, self.p["x0_m"], self.p["x1_m"],
                                 factor, a, b)
        return p


@hookimpl
def sphframe_register_operators(registry):
    registry.add("sponge", Sponge)
