"""Rheology laws: apparent viscosity eta(gamma_dot) as a pure function of the shear rate, with
documented parameters (SI units in their names), each evaluated in one compiled, parallel
loop over the particles per step.

gamma_dot = sqrt(2 D:D) [1/s] (the ``shear_rate`` field); eta [Pa s] (the ``viscosity``
field). The regularised yield-stress laws (Papanastasiou 1987) replace the plastic term
tau_y / gamma_dot by tau_y (1 - exp(-m gamma_dot)) / gamma_dot, which is finite at rest
(tau_y m) and within exp(-m gamma_dot) of the ideal law above gamma_dot ~ 5/m.
"""

from __future__ import annotations

import math

from numba import njit, prange

from sphframe import REQUIRED, Param, RheologyLaw, hookimpl


@njit(cache=True, inline="always")
def _plastic(gamma, tau_y, m):
    """tau_y (1 - exp(-m gamma)) / gamma, with its limit tau_y m at gamma = 0."""
    x = m * gamma
    if x < 1e-8:
        return tau_y * m * (1.0 - 0.5 * x)
    return tau_y * (-math.expm1(-x)) / gamma


@njit(cache=True, parallel=True)
def _power_law(gamma, k, n, gamma_min, out):
    for i in prange(gamma.shape[0]):
        out[i] = k * max(gamma[i], gamma_min) ** (n - 1.0)


@njit(cache=True, parallel=True)
def _cross(gamma, eta0, eta_inf, lam, m, out):
    for i in prange(gamma.shape[0]):
        out[i] = eta_inf + (eta0 - eta_inf) / (1.0 + (lam * gamma[i]) ** m)


@njit(cache=True, parallel=True)
def _carreau_yasuda(gamma, eta0, eta_inf, lam, n, a, out):
    for i in prange(gamma.shape[0]):
        out[i] = eta_inf + (eta0 - eta_inf) * (1.0 + (lam * gamma[i]) ** a) ** ((n - 1.0) / a)


@njit(cache=True, parallel=True)
def _herschel_bulkley(gamma, tau_y, k, n, m, out):
    # the power-law part is held at its value at gamma = 1/m below the regularisation's own
    # shear-rate scale, so that n < 1 stays finite at rest (n = 1: Bingham exactly)
    g_min = 1.0 / m
    for i in prange(gamma.shape[0]):
        g = gamma[i]
        out[i] = k * max(g, g_min) ** (n - 1.0) + _plastic(g, tau_y, m)


@njit(cache=True, parallel=True)
def _bingham(gamma, tau_y, mu_p, m, out):
    for i in prange(gamma.shape[0]):
        out[i] = mu_p + _plastic(gamma[i], tau_y, m)


class Newtonian(RheologyLaw):
    """Newtonian fluid: eta = mu_Pa_s, whatever the shear rate."""

    params = {"mu_Pa_s": Param(1.0e-3, "dynamic viscosity (water at 20 C: 1.0e-3)", ge=0.0)}

    def viscosity(self, gamma_dot, out):
        out.fill(self.p["mu_Pa_s"])

    def max_viscosity(self):
        return self.p["mu_Pa_s"]


class PowerLaw(RheologyLaw):
    """Power-law (Ostwald-de Waele) fluid: eta = K max(gamma_dot, gamma_dot_min)^(n - 1).

    n < 1 shear-thinning, n > 1 shear-thickening, n = 1 Newtonian (mu = K). The floor
    ``gamma_dot_min_1_s`` keeps a shear-thinning fluid's viscosity finite at rest.
    """

    params = {
        "K_Pa_sn": Param(REQUIRED, "consistency K [Pa s^n]", gt=0.0),
        "n": Param(REQUIRED, "flow index n [-]", gt=0.0, le=3.0),
        "gamma_dot_min_1_s": Param(1.0e-3, "shear rate below which eta is held at its value "
                                           "there [1/s]", gt=0.0),
    }

    def viscosity(self, gamma_dot, out):
        _power_law(gamma_dot, self.p["K_Pa_sn"], self.p["n"], self.p["gamma_dot_min_1_s"], out)

    def max_viscosity(self):
        p = self.p
        return p["K_Pa_sn"] * p["gamma_dot_min_1_s"] ** (p["n"] - 1.0) if p["n"] < 1 else math.inf


class Cross(RheologyLaw):
    """Cross (1965) fluid: eta = eta_inf + (eta0 - eta_inf) / (1 + (lambda gamma_dot)^m)."""

    params = {
        "eta0_Pa_s": Param(REQUIRED, "zero-shear viscosity eta0 [Pa s]", gt=0.0),
        "eta_inf_Pa_s": Param(0.0, "infinite-shear viscosity eta_inf [Pa s]", ge=0.0),
        "lambda_s": Param(REQUIRED, "time constant lambda [s]", gt=0.0),
        "m": Param(1.0, "rate index m [-]", gt=0.0, le=4.0),
    }

    def viscosity(self, gamma_dot, out):
        p = self.p
        _cross(gamma_dot, p["eta0_Pa_s"], p["eta_inf_Pa_s"], p["lambda_s"], p["m"], out)

    def max_viscosity(self):
        return max(self.p["eta0_Pa_s"], self.p["eta_inf_Pa_s"])


class CarreauYasuda(RheologyLaw):
    """Carreau-Yasuda fluid: eta = eta_inf + (eta0 - eta_inf) (1 + (lambda gamma_dot)^a)^((n-1)/a).

    a = 2 is the Carreau law.
    """

    params = {
        "eta0_Pa_s": Param(REQUIRED, "zero-shear viscosity eta0 [Pa s]", gt=0.0),
        "eta_inf_Pa_s": Param(0.0, "infinite-shear viscosity eta_inf [Pa s]", ge=0.0),
        "lambda_s": Param(REQUIRED, "time constant lambda [s]", gt=0.0),
        "n": Param(REQUIRED, "power-law index n [-]", gt=0.0, le=3.0),
        "a": Param(2.0, "Yasuda exponent a [-] (2: Carreau)", gt=0.0, le=10.0),
    }

    def viscosity(self, gamma_dot, out):
        p = self.p
        _carreau_yasuda(gamma_dot, p["eta0_Pa_s"], p["eta_inf_Pa_s"], p["lambda_s"], p["n"],
                        p["a"], out)

    def max_viscosity(self):
        p = self.p
        return max(p["eta0_Pa_s"], p["eta_inf_Pa_s"]) if p["n"] <= 1 else math.inf


class Bingham(RheologyLaw):
    """Bingham plastic, Papanastasiou-regularised:
    eta = mu_p + tau_y (1 - exp(-m gamma_dot)) / gamma_dot (eta = mu_p + tau_y m at rest)."""

    params = {
        "tau_y_Pa": Param(REQUIRED, "yield stress tau_y [Pa]", ge=0.0),
        "mu_p_Pa_s": Param(REQUIRED, "plastic viscosity mu_p [Pa s]", ge=0.0),
        "m_s": Param(REQUIRED, "Papanastasiou regularisation m [s]; eta at rest is "
                           "mu_p + tau_y m", gt=0.0),
    }

    def viscosity(self, gamma_dot, out):
        p = self.p
        _bingham(gamma_dot, p["tau_y_Pa"], p["mu_p_Pa_s"], p["m_s"], out)

    def max_viscosity(self):
        p = self.p
        return p["mu_p_Pa_s"] + p["tau_y_Pa"] * p["m_s"]


class HerschelBulkley(RheologyLaw):
    """Herschel-Bulkley fluid, Papanastasiou-regularised:
    eta = K max(gamma_dot, 1/m)^(n - 1) + tau_y (1 - exp(-m gamma_dot)) / gamma_dot.

    The power-law part is held at its value at gamma_dot = 1/m below that rate, the
    regularisation's own scale, so that a shear-thinning (n < 1) fluid stays finite at rest.
    """

    params = {
        "tau_y_Pa": Param(REQUIRED, "yield stress tau_y [Pa]", ge=0.0),
        "K_Pa_sn": Param(REQUIRED, "consistency K [Pa s^n]", gt=0.0),
        "n": Param(REQUIRED, "flow index n [-]", gt=0.0, le=3.0),
        "m_s": Param(REQUIRED, "Papanastasiou regularisation m [s]", gt=0.0),
    }

    def viscosity(self, gamma_dot, out):
        p = self.p
        _herschel_bulkley(gamma_dot, p["tau_y_Pa"], p["K_Pa_sn"], p["n"], p["m_s"], out)

    def max_viscosity(self):
        p = self.p
        if p["n"] > 1:
            return math.inf
        return p["K_Pa_sn"] * (1.0 / p["m_s"]) ** (p["n"] - 1.0) + p["tau_y_Pa"] * p["m_s"]


LAWS = {"newtonian": Newtonian, "power_law": PowerLaw, "cross": Cross,
        "carreau_yasuda": CarreauYasuda, "bingham": Bingham,
        "herschel_bulkley": HerschelBulkley}


@hookimpl
def sphframe_register_rheology(registry):
    for name, cls in LAWS.items():
        registry.add(name, cls)
