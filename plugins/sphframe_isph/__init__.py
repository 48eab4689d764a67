"""The three-step incompressible SPH scheme of the paper, as step operators.

One time step, n -> n+1 (``scheme.steps`` in a case file lists them in this order)::

    body_force -> viscosity -> move_intermediate -> continuity -> pressure_explicit
               -> pressure_correction -> xsph -> move_final

``pressure_projection`` (an orthogonal projection, not in the paper) can replace
``pressure_explicit``; ``shifting`` and ``startup_damping`` are optional extras.
Registered through the ``sphframe`` entry-point group; uses only sphframe's public API.
"""

from sphframe import Scheme, hookimpl

from .projection import PressureProjection
from .steps import (BodyForce, Continuity, DampingZone, MoveFinal, MoveIntermediate, PressureCorrection,
                    PressureExplicit, Shifting, StartupDamping, Viscosity, XSPH)

OPERATORS = {
    "body_force": BodyForce,
    "viscosity": Viscosity,
    "move_intermediate": MoveIntermediate,
    "continuity": Continuity,
    "pressure_explicit": PressureExplicit,
    "pressure_projection": PressureProjection,
    "pressure_correction": PressureCorrection,
    "xsph": XSPH,
    "move_final": MoveFinal,
    "shifting": Shifting,
    "startup_damping": StartupDamping,
    "damping_zone": DampingZone,
}


#: sphframe's default, and the values every step's own ``params`` default to: the paper's
#: three steps with the pressure from an implicit orthogonal projection (docs/method.md) whose
#: gradient carries the summation-by-parts correction next to the free surface (sbp.py): the
#: divergence is exact for uniform and linear velocities there, so a falling block stays
#: pressure-free, a standing wave has the right period and a collapsing column is not held
#: back, and the projection stays orthogonal. Walls extrapolate the fluid pressure
#: hydrostatically; particle shifting keeps the particles spread.
#:
#: Why each value: viscosity acts on v^n before the body force (acting on v^n + g dt, the
#: no-slip walls would shear the g dt that the projection removes again, a rotational residue
#: that made a tank at rest drift by 5e-5 m/s per second at dt = 0.01 s; 1.7e-8 m/s after 4 s
#: in this order). No continuity step: the projection needs no rho*, and volumes m/rho* that
#: follow the velocity feed a position mode growing by 0.28 % per step at dt = 0.01 s (0.03 %
#: without). Without the surface defect's damping, particles pair up next to a moving free
#: surface (grid-scale velocities the projection cannot see): a light smoothing of the
#: velocity (xsph.velocity_epsilon = 0.01) damps them. Without its braking either, a jet
#: particle sliding up a wall is held up by the static walls' hydrostatic extrapolation and
#: climbs too high: films of fewer than 5 fluid neighbours give the walls no pressure (a
#: particle at rest has 7 or more). The grid-scale penalty beta = 0.1 halves the CG
#: iterations of beta = 0.01 (55 -> 24 a step in the dam break at dx = 0.01 m) at no cost in
#: wave damping when converged (period +3.1 % instead of +2.8 %, docs/method.md).
DEFAULT = Scheme(
    steps=("viscosity", "body_force", "move_intermediate", "pressure_projection",
           "pressure_correction", "xsph", "move_final", "shifting"),
    description="implicit orthogonal projection (compiled Krylov) with a summation-by-parts "
                "gradient at the free surface, static walls, shifting, adaptive dt: quiet at "
                "rest, free fall exact, waves and collapses right (docs/method.md)")

#: The paper's three-step scheme as published: explicit pressure (Eq. 17, one Jacobi sweep),
#: the symmetric pressure gradient (Eq. 5), pressure solved on the wall layer, XSPH on the
#: position only, the prediction with v**.
PAPER = Scheme(
    steps=("body_force", "viscosity", "move_intermediate", "continuity", "pressure_explicit",
           "pressure_correction", "xsph", "move_final"),
    shared={"pressure_gradient": "symmetric"},
    step_params={"move_intermediate": {"velocity": "intermediate"},
                 "xsph": {"velocity_epsilon": 0.0}},
    boundary_params={"tank": {"wall_pressure": "solved", "film_fluid_neighbours": 0}},
    description="the paper's scheme as published: explicit pressure (Eq. 17), symmetric "
                "gradient, walls solved (use with time.step = 'fixed')")

#: The default without its surface correction: the plain projection with the corrected
#: gradient it is the adjoint of. Its divergence is not exact at a free surface: it holds a
#: collapsing column back and damps waves.
PROJECTION = DEFAULT.variant(
    shared={"pressure_gradient": "corrected"},
    step_params={"pressure_projection": {"surface_correction": False, "smoothing": 0.01},
                 "xsph": {"velocity_epsilon": 0.0}},
    boundary_params={"tank": {"film_fluid_neighbours": 0}},
    description="the default without its surface correction: implicit orthogonal projection, "
                "corrected gradient, static walls, shifting: quiet at rest; holds a collapsing "
                "free surface back and damps waves (docs/method.md)")

#: The plain projection's steps with the consistent pressure Poisson equation instead of the
#: orthogonal projection: the corrected divergence of v** as its source, so a free surface
#: that moves (waves, a falling block) sees no spurious pressure. Not energy-stable: the dam
#: break gains 1.3 % of its energy at the wall impact and its run-up jet leaves the tank
#: (docs/method.md).
#: rtol 1e-6: at 1e-4 the un-removed divergence gains 3 % of the energy by t = 0.4 s.
PPE = PROJECTION.variant(
    step_params={"pressure_projection": {"formulation": "ppe", "rtol": 1e-6}},
    description="the plain projection with the consistent pressure Poisson equation: waves "
                "and free fall right, quiet at rest; not energy-stable, fails at violent wall "
                "impacts (experimental, docs/method.md)")


@hookimpl
def sphframe_register_schemes(registry):
    registry.add("default", DEFAULT, DEFAULT.description)
    registry.add("paper", PAPER, PAPER.description)
    registry.add("ppe", PPE, PPE.description)
    registry.add("projection", PROJECTION, PROJECTION.description)


@hookimpl
def sphframe_register_operators(registry):
    for name, cls in OPERATORS.items():
        registry.add(name, cls)
