"""What the ISPH steps need from a boundary: the pressure of its particles, and distances to its
wall surfaces.

A boundary is any :class:`sphframe.Boundary` (registered by any plugin through
``sphframe_register_boundaries``); the core knows nothing of pressures. To work with the steps of
this plugin, a boundary also defines the methods of :class:`PressureBoundary` that apply to it —
most simply by inheriting from it next to ``Boundary``, as the standard tank and piston do::

    from sphframe import Boundary
    from sphframe_isph.boundary import PressureBoundary, PressureMap

    class MyWall(Boundary, PressureBoundary):
        def update_pressure(self, particles, nbrs, dt): ...

The steps reach the boundaries through the functions of this module (:func:`update_pressure`,
:func:`pressure_maps`, :func:`has_pressure_map`, :func:`wall_distances`), which read these
methods by name: a boundary that defines none of them (one written for another scheme) counts
as "no pressure to set, no pressure map, no wall geometry", and a step that needs one of them
stops with a :class:`sphframe.CaseError` naming the boundary.

Who calls what: ``pressure_explicit`` calls :meth:`PressureBoundary.update_pressure` after
every Jacobi sweep; ``pressure_projection`` checks :meth:`PressureBoundary.has_pressure_map`
at set-up and reads :meth:`PressureBoundary.pressure_map` every step; ``viscosity`` with
``wall_velocity = "mirror"`` (Morris et al. 1997's no-slip) calls
:meth:`PressureBoundary.wall_distance` every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PressureMap:
    """Boundary pressure as an affine map of the fluid pressure (see
    :meth:`PressureBoundary.pressure_map`): ``P_r = sum_k weights_k P_{cols_k}`` over the
    entries k with ``rows_k = r``, plus ``offset`` [Pa] at ``offset_rows``. Indices are particle
    indices."""

    rows: np.ndarray
    cols: np.ndarray
    weights: np.ndarray
    offset_rows: np.ndarray
    offset: np.ndarray


class PressureBoundary:
    """The methods through which the ISPH steps set and read a boundary's pressure and its
    wall distances; each default says "this boundary has none". Mix it into a
    :class:`sphframe.Boundary` subclass and override what applies."""

    def update_pressure(self, particles, nbrs, dt: float) -> None:
        """Set the pressure of particles on which the pressure equation is not solved.

        Called by pressure solvers after each sweep of the step ``dt`` [s], with the neighbour
        table (its ``nbrs.pairs(particles.position)`` is the pair table the solver uses);
        ``particles.velocity`` is then the intermediate velocity v** of the projection.
        """

    def pressure_map(self, particles, nbrs) -> PressureMap | None:
        """This boundary's particle pressures as an affine function of the fluid pressure, for
        pressure solvers that solve for the fluid pressure alone (``pressure_projection``):
        ``P[rows] += weights * P[cols]`` summed per row, plus ``offset`` on ``offset_rows``.

        Called once per step at the positions the solver uses; must agree with what
        :meth:`update_pressure` sets. Return None (the default) if the pressure is not such a
        map, and say so in :meth:`has_pressure_map`.
        """
        return None

    def has_pressure_map(self) -> bool:
        """Whether :meth:`pressure_map` gives a map in this configuration (checked by solvers
        that need one before the first step, so a wrong case fails with a clear message)."""
        return False

    def wall_distance(self, particles, out) -> bool:
        """Distances to this boundary's wall surfaces [m], for no-slip conditions that mirror
        the fluid's velocity (Morris et al. 1997): lower ``out[i]`` for each fluid particle to
        its distance from the nearest wall surface if that is smaller, and set ``out`` of this
        boundary's own particles to their depth behind the surface. Return False (the
        default) if the boundary has no such geometry."""
        return False


def update_pressure(boundaries, particles, nbrs, dt: float) -> None:
    """:meth:`PressureBoundary.update_pressure` of every boundary of the
    :class:`sphframe.BoundarySet` ``boundaries`` that has it, in case-file order."""
    for b in boundaries.items:
        method = getattr(b, "update_pressure", None)
        if method is not None:
            method(particles, nbrs, dt)


def has_pressure_map(boundary) -> bool:
    """:meth:`PressureBoundary.has_pressure_map` of one boundary (False where it has none)."""
    method = getattr(boundary, "has_pressure_map", None)
    return bool(method()) if method is not None else False


def pressure_maps(boundaries, particles, nbrs) -> list:
    """``[(boundary, PressureMap or None), ...]`` in case-file order."""
    out = []
    for b in boundaries.items:
        method = getattr(b, "pressure_map", None)
        out.append((b, method(particles, nbrs) if method is not None else None))
    return out


def wall_distances(boundaries, particles, out) -> list:
    """Fill ``out`` (see :meth:`PressureBoundary.wall_distance`; fluid entries start at inf)
    from every boundary; return the boundaries that have no wall geometry."""
    out[: particles.n_fluid] = np.inf
    missing = []
    for b in boundaries.items:
        method = getattr(b, "wall_distance", None)
        if method is None or not method(particles, out):
            missing.append(b)
    return missing
