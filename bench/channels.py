"""Channel flows of every bundled rheology law against their analytic profiles, and the
start-up Poiseuille series. Never part of the tests (tests/test_poiseuille.py,
test_power_law_channel.py and test_bingham.py assert the numbers).

    python bench/channels.py

Runs the plates 1 mm apart of cases/poiseuille*.toml (periodic along x, body force
F = 2e-4 m/s^2) for the six laws, prints each profile's relative L2 error against the steady
analytic one, and writes docs/img/channel_profiles.png, docs/img/poiseuille_startup.png and
bench/results/channels.json. The references are the formulas of ../shared/reference/README.md,
written here independently of the code under test: closed forms for the Newtonian, power-law,
Bingham and Herschel-Bulkley channels; for Cross and Carreau-Yasuda u(y) = integral from |y|
to h of gamma_dot(tau = rho F s) ds, gamma_dot found by bisection of tau = eta(gamma_dot)
gamma_dot. About 2 minutes on 2 cores.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import sphframe

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_poiseuille import L, NU, TIMES, U_MAX, series  # noqa: E402

RHO, F = 1000.0, 2e-4
G = RHO * F
H = L / 2


def _bisect_rate(tau, stress):
    """gamma_dot [1/s] with stress(gamma_dot) = tau, stress increasing, on a log scale."""
    lo, hi = 1e-12, 1e6
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stress(mid) < tau else (lo, mid)
    return math.sqrt(lo * hi)


def quadrature_profile(y, eta):
    """Steady u(|y|) of a generalized-Newtonian law eta(gamma_dot) in the channel [m/s]."""
    s = np.linspace(0.0, H, 4001)
    rate = np.array([_bisect_rate(G * si, lambda g: eta(g) * g) if si > 0 else 0.0 for si in s])
    # u(s) = integral from s to h of rate: cumulative trapezoid from the wall inwards
    seg = 0.5 * (rate[1:] + rate[:-1]) * np.diff(s)
    u = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
    return np.interp(np.abs(y), s, u)


def yield_profile(y, tau_y, k, n):
    """Herschel-Bulkley (n = 1: Bingham) channel, the ideal (unregularised) law [m/s]."""
    e = (n + 1) / n
    c = n / ((n + 1) * k ** (1 / n) * G)
    return c * ((G * H - tau_y) ** e - np.maximum(G * np.abs(y) - tau_y, 0.0) ** e)


LAWS = {
    "newtonian": dict(case="poiseuille", overrides={},
                      exact=lambda y: series(y + H, 1.0),
                      label="Newtonian, mu = 1e-3 Pa s (t = 1 s, series)"),
    "power_law n=0.5": dict(
        case="poiseuille_power_law", overrides={},
        exact=lambda y: 0.5 / 1.5 * (G / 2.6e-4) ** 2 * (H ** 3 - np.abs(y) ** 3),
        label="power law, K = 2.6e-4 Pa s^n, n = 0.5"),
    "power_law n=1.5": dict(
        case="poiseuille_power_law",
        overrides={"time__dt_s": 1e-4, "rheology": {"law": "power_law", "K_Pa_sn": 4.2e-3,
                                                    "n": 1.5, "gamma_dot_min_1_s": 1e-3}},
        exact=lambda y: 1.5 / 2.5 * (G / 4.2e-3) ** (1 / 1.5)
        * (H ** (2.5 / 1.5) - np.abs(y) ** (2.5 / 1.5)),
        label="power law, K = 4.2e-3 Pa s^n, n = 1.5"),
    "bingham": dict(case="poiseuille_bingham", overrides={},
                    exact=lambda y: yield_profile(y, 5e-5, 1e-3, 1.0),
                    label="Bingham, tau_y = 5e-5 Pa, mu_p = 1e-3 Pa s, m = 1e4 s"),
    "herschel_bulkley": dict(
        case="poiseuille_bingham",
        overrides={"time__end_s": 2.0,
                   "rheology": {"law": "herschel_bulkley", "tau_y_Pa": 5e-5, "K_Pa_sn": 2e-4,
                                "n": 0.5, "m_s": 1e4}},
        exact=lambda y: yield_profile(y, 5e-5, 2e-4, 0.5),
        label="Herschel-Bulkley, tau_y = 5e-5 Pa, K = 2e-4 Pa s^n, n = 0.5"),
    "cross": dict(
        case="poiseuille_bingham",
        overrides={"time__end_s": 2.0,
                   "rheology": {"law": "cross", "eta0_Pa_s": 5e-3, "eta_inf_Pa_s": 5e-4,
                                "lambda_s": 200.0, "m": 1.0}},
        exact=lambda y: quadrature_profile(
            y, lambda g: 5e-4 + (5e-3 - 5e-4) / (1 + (200.0 * g) ** 1.0)),
        label="Cross, eta0 = 5e-3, eta_inf = 5e-4 Pa s, lambda = 200 s, m = 1"),
    "carreau_yasuda": dict(
        case="poiseuille_bingham",
        overrides={"time__end_s": 2.0,
                   "rheology": {"law": "carreau_yasuda", "eta0_Pa_s": 5e-3,
                                "eta_inf_Pa_s": 5e-4, "lambda_s": 200.0, "n": 0.5, "a": 2.0}},
        exact=lambda y: quadrature_profile(
            y, lambda g: 5e-4 + (5e-3 - 5e-4) * (1 + (200.0 * g) ** 2.0) ** ((0.5 - 1) / 2.0)),
        label="Carreau-Yasuda, eta0 = 5e-3, eta_inf = 5e-4 Pa s, lambda = 200 s, n = 0.5, a = 2"),
}


class Centreline:
    """Centreline u/u_max after every step, and the profiles at the reference times."""

    def __init__(self):
        self.t, self.u, self.profiles = [], [], {}

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        p = sim.particles
        y, u = p.position[: p.n_fluid, 1], p.velocity[: p.n_fluid, 0]
        self.t.append(sim.t)
        self.u.append(u[np.abs(y - L / 2) < 0.75 * sim.ctx.dx_m].mean() / U_MAX)
        for t in TIMES:
            if abs(sim.t - t) < 1e-12:
                self.profiles[t] = (y.copy(), u.copy())


def rows(y, u, dx):
    """Means per particle row (the profile as the particles' rows give it)."""
    k = np.round(y / dx - 0.5)
    keys = np.unique(k)
    return (np.array([y[k == r].mean() for r in keys]), np.array([u[k == r].mean() for r in keys]))


def run_profiles(tmp):
    out = {}
    for name, spec in LAWS.items():
        t0 = time.perf_counter()
        res = sphframe.run(spec["case"], out=f"{tmp}/{name.replace(' ', '_')}",
                           output__writers=[], output__progress=False, **spec["overrides"])
        p = res.particles
        y, u = p.position[: p.n_fluid, 1] - H, p.velocity[: p.n_fluid, 0]
        exact = spec["exact"](y)
        l2 = float(np.sqrt(np.mean((u - exact) ** 2) / np.mean(exact ** 2)))
        ym, um = rows(y, u, res.summary["dx_m"])
        out[name] = {"label": spec["label"], "L2": l2, "dx_m": res.summary["dx_m"],
                     "mean_dt_s": res.summary["t_end_s"] / res.summary["steps"],
                     "steps": res.summary["steps"],
                     "wall_s": time.perf_counter() - t0, "y_m": ym.tolist(), "u_m_s": um.tolist(),
                     "u_max_exact_m_s": float(spec["exact"](np.array([0.0]))[0])}
        print(f"{name:18s} L2 {100 * l2:5.2f} %  dx {res.summary['dx_m']:.2e} m  "
              f"dt {out[name]['mean_dt_s']:.1e} s  {res.summary['steps']} steps  "
              f"{out[name]['wall_s']:.1f} s")
    return out


def run_startup(tmp):
    out = {}
    for name, overrides in (("explicit, dt = 2.25e-4 s", {}),
                            ("implicit, dt = 2.25e-3 s", {"time__dt_s": 2.25e-3})):
        probe = Centreline()
        sphframe.run("poiseuille", plugins=[probe], out=f"{tmp}/start_{len(out)}",
                     output__writers=[], output__progress=False, **overrides)
        out[name] = {"t_s": probe.t, "centre": probe.u,
                     "at_reference": {str(t): probe.u[int(np.argmin(np.abs(np.array(probe.t) - t)))]
                                      for t in TIMES},
                     "profiles": {str(t): rows(*v, 5e-5) for t, v in probe.profiles.items()}}
        print(name + ": " + ", ".join(f"t = {t}: {100 * (c / TIMES[float(t)] - 1):+.2f} %"
                                      for t, c in out[name]["at_reference"].items()))
    return out


def plot_profiles(rows_by_law, path):
    fig = Figure(figsize=(11, 6.6))
    for k, (name, r) in enumerate(rows_by_law.items()):
        ax = fig.add_subplot(2, 4, k + 1)
        yy = np.linspace(-H, H, 401)
        ref = LAWS[name]["exact"](yy)
        scale = r["u_max_exact_m_s"]
        ax.plot(ref / scale, yy / L, "k-", lw=1, label="analytic")
        ax.plot(np.array(r["u_m_s"]) / scale, np.array(r["y_m"]) / L, "o", ms=3,
                color="tab:blue", label="sphframe")
        ax.set_title(f"{name}\nL2 {100 * r['L2']:.2f} %", fontsize=8)
        ax.set_xlabel("u / u_max (analytic)", fontsize=8)
        if k % 4 == 0:
            ax.set_ylabel("y / L", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_xlim(0, 1.1)
    ax = fig.add_subplot(2, 4, 8)
    ax.axis("off")
    ax.text(0, 1, "Steady channel profiles, plates L = 1 mm apart,\nF = 2e-4 m/s^2, periodic in x.\n\n"
            + "\n".join(f"{n}:\n   " + LAWS[n]["label"].replace(", ", ",\n   ", 1)
                        for n in rows_by_law), fontsize=6, va="top")
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def plot_startup(start, path):
    fig = Figure(figsize=(10, 4))
    ax = fig.add_subplot(1, 2, 1)
    tt = np.linspace(1e-4, 1.0, 400)
    ax.plot(tt, series(np.array(L / 2), tt) / U_MAX, "k-", lw=1, label="series (Morris 1997)")
    for (name, r), style in zip(start.items(), ("-", "--")):
        ax.plot(r["t_s"], r["centre"], style, lw=1.2, label=f"sphframe, {name}")
    ax.plot(list(TIMES), list(TIMES.values()), "ks", ms=5, mfc="none", label="reference values")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("centreline u / u_max")
    ax.legend(fontsize=7)
    ax = fig.add_subplot(1, 2, 2)
    yy = np.linspace(0, L, 201)
    r = start["explicit, dt = 2.25e-4 s"]
    for t in TIMES:
        ax.plot(series(yy, t) / U_MAX, yy / L, "k-", lw=0.8)
        y, u = r["profiles"][str(t)]
        ax.plot(np.asarray(u) / U_MAX, np.asarray(y) / L, "o", ms=3, label=f"t = {t} s")
    ax.set_xlabel("u / u_max")
    ax.set_ylabel("y / L")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        start = run_startup(tmp)
        profiles = run_profiles(tmp)
    plot_profiles(profiles, ROOT / "docs" / "img" / "channel_profiles.png")
    plot_startup(start, ROOT / "docs" / "img" / "poiseuille_startup.png")
    for r in start.values():
        r["profiles"] = {t: [a.tolist() for a in v] for t, v in r["profiles"].items()}
    out = ROOT / "bench" / "results" / "channels.json"
    out.write_text(json.dumps({"profiles": profiles, "startup": start,
                               "nu_m2_s": NU}, indent=1) + "\n")
    print(f"wrote docs/img/channel_profiles.png, docs/img/poiseuille_startup.png, {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
