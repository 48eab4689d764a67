"""The three-step incompressible SPH scheme of the paper, as step operators.

One time step, n -> n+1 (``scheme.steps`` in a case file lists them in this order)::

    body_force -> viscosity -> move_intermediate -> continuity -> pressure_explicit
               -> pressure_correction -> xsph -> move_final

``pressure_projection`` (an orthogonal projection, not in the paper) can replace
``pressure_explicit``; ``shifting`` and ``startup_damping`` are optional extras.
Registered through the ``sphframe`` entry-point group; uses only sphframe's public API.
"""

from sphframe import hookimpl

from .steps import (BodyForce, Continuity, MoveFinal, MoveIntermediate, PressureCorrection,
                    PressureExplicit, PressureProjection, Shifting, StartupDamping,
                    Viscosity, XSPH)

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
}


@hookimpl
def sphframe_register_operators(registry):
    for name, cls in OPERATORS.items():
        registry.add(name, cls)
