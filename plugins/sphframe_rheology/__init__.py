"""Rheology laws: apparent viscosity eta(gamma_dot) as a pure function with documented
parameters (units in their names). This issue ships the Newtonian law."""

from __future__ import annotations

from sphframe import Param, RheologyLaw, hookimpl


class Newtonian(RheologyLaw):
    """Newtonian fluid: eta = mu_Pa_s, whatever the shear rate."""

    params = {"mu_Pa_s": Param(1.0e-3, "dynamic viscosity (water at 20 C: 1.0e-3)", ge=0.0)}

    def viscosity(self, gamma_dot, out):
        out.fill(self.p["mu_Pa_s"])

    def max_viscosity(self):
        return self.p["mu_Pa_s"]


@hookimpl
def sphframe_register_rheology(registry):
    registry.add("newtonian", Newtonian)
