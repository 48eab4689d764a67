"""The Casson law (Casson 1959), for blood, chocolate, paints: sqrt(tau) = sqrt(tau_y) +
sqrt(mu_inf gamma_dot) above the yield stress, so the apparent viscosity is

    eta = (sqrt(tau_y (1 - exp(-m gamma_dot)) / gamma_dot) + sqrt(mu_inf))^2

with the yield term regularised as Papanastasiou's (finite at rest: (sqrt(tau_y m) +
sqrt(mu_inf))^2). The law is evaluated in one compiled, parallel loop per step, like the
built-in laws: sphframe calls ``viscosity`` once per step with every particle's shear rate.
"""

import math

from numba import njit, prange

from sphframe import REQUIRED, Param, RheologyLaw, hookimpl


@njit(cache=True, parallel=True)
def casson_viscosity(gamma, tau_y, mu_inf, m, out):
    """eta [Pa s] for each shear rate ``gamma`` [1/s] into ``out``."""
    root_mu = math.sqrt(mu_inf)
    for i in prange(gamma.shape[0]):
        g = gamma[i]
        x = m * g
        if x < 1e-8:                       # the limit tau_y m at rest
            yield_part = tau_y * m * (1.0 - 0.5 * x)
        else:
            yield_part = tau_y * (-math.expm1(-x)) / g
        s = math.sqrt(yield_part) + root_mu
        out[i] = s * s


class Casson(RheologyLaw):
    """Casson fluid, Papanastasiou-regularised:
    eta = (sqrt(tau_y (1 - exp(-m gamma_dot)) / gamma_dot) + sqrt(mu_inf))^2."""

    params = {
        "tau_y_Pa": Param(REQUIRED, "yield stress tau_y [Pa]", ge=0.0),
        "mu_inf_Pa_s": Param(REQUIRED, "Casson (high-shear) viscosity mu_inf [Pa s]", ge=0.0),
        "m_s": Param(100.0, "regularisation m [s]; eta at rest is (sqrt(tau_y m) + "
                            "sqrt(mu_inf))^2", gt=0.0),
    }

    def viscosity(self, gamma_dot, out):
        p = self.p
        casson_viscosity(gamma_dot, p["tau_y_Pa"], p["mu_inf_Pa_s"], p["m_s"], out)

    def max_viscosity(self):
        p = self.p
        return (math.sqrt(p["tau_y_Pa"] * p["m_s"]) + math.sqrt(p["mu_inf_Pa_s"])) ** 2


@hookimpl
def sphframe_register_rheology(registry):
    registry.add("casson", Casson)
