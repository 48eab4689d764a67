"""Fixed walls made of particles (Koshizuka et al. 1998): a rectangular tank."""

from sphframe import hookimpl

from .tank import Tank


@hookimpl
def sphframe_register_boundaries(registry):
    registry.add("tank", Tank)
