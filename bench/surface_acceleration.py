"""Diagnostic: how much of gravity's restoring force the free surface feels, in one step.

The still tank (1 m wide, 0.5 m deep) is displaced into linear theory's first sloshing mode at
its largest elevation, a = 0.01 m, at rest: each fluid particle moves up by
a cos(kx) sinh(ky) / sinh(kd) (d the depth of the surface particles' centres, so that P = 0
sits on the displaced surface). One step of the scheme gives each particle its acceleration,
which linear theory predicts as -w^2 a cos(kx) sinh(ky) / sinh(kd), w^2 = g k tanh(kd). The
least-squares ratio of the two over a layer of particles (layer 0 = the surface particles;
particles near the tank's middle, where cos(kx) is small, are left out) estimates
w_num^2 / w^2 there: 1 for a scheme with no dispersion error, and the surface layer's ratio
is what sets a wave's speed (a ratio r slows a wave by about 1 - sqrt(r)).

    python bench/surface_acceleration.py                        # default and ppe, three dx
    python bench/surface_acceleration.py --dx 0.02 --schemes default --set steps.xsph.epsilon=0
    python bench/surface_acceleration.py --gradient --schemes default projection

``--gradient`` instead applies the projection's gradient (its matrix B after the step, the
surface correction's changes included: a diagnostic that reads the operator's internals) to
linear theory's pressure in the same displaced tank, rho g (d - y) + rho g a cos(kx)
cosh(ky) / cosh(kd), and compares the vertical dynamic part with the exact one, layer by
layer, away from the side walls (whose static pressure maps know no waves).

Never part of the test run. docs/method.md ("Dispersion at the free surface") quotes it.
"""

from __future__ import annotations

import argparse
import tempfile

import numpy as np

import sphframe
from sphframe.case import parse_value

G = 9.81
WIDTH_M, AMPLITUDE_M = 1.0, 0.01


def _displace(p) -> float:
    """Move the fluid up into the mode at rest (module docstring); returns the depth d [m]."""
    nf = p.n_fluid
    depth = float(p.position[:nf, 1].max())
    k = np.pi / WIDTH_M
    x, y = p.position[:nf, 0], p.position[:nf, 1]
    p.position[:nf, 1] += AMPLITUDE_M * np.cos(k * x) * np.sinh(k * y) / np.sinh(k * depth)
    p.velocity[:nf] = 0.0
    return depth


class _Displaced:
    """Test plugin: displaces the fluid into the mode at rest, keeps the first step's
    acceleration and positions."""

    def __init__(self):
        self.acc = None

    @sphframe.hookimpl
    def sphframe_run_start(self, sim):
        self.depth = _displace(sim.particles)

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        if self.acc is None:  # the particles are sorted by cell: keep positions with them
            p = sim.particles
            self.acc = p.velocity[:p.n_fluid].copy() / sim.dt
            self.pos = p.position[:p.n_fluid].copy()


def layer_ratios(dx: float, scheme: str, over: dict, layers: int = 4) -> list[float]:
    """w_num^2 / w^2 per layer below the surface (see the module docstring)."""
    grab = _Displaced()
    keys = {k.replace(".", "__"): v for k, v in over.items()}
    if scheme != "default":
        keys["scheme__name"] = scheme
    with tempfile.TemporaryDirectory() as tmp:
        sphframe.run("still_tank", plugins=[grab], out=tmp, output__writers=[],
                     output__progress=False, tf=1e-3, dx=dx, time__dt_s=1e-3, **keys)
    k, d = np.pi / WIDTH_M, grab.depth
    w2 = G * k * np.tanh(k * d)
    x, y = grab.pos[:, 0], grab.pos[:, 1]
    ref = -w2 * AMPLITUDE_M * np.cos(k * x) * np.sinh(k * y) / np.sinh(k * d)
    layer = np.round((d - y) / dx).astype(int)
    out = []
    for j in range(layers):
        m = (layer == j) & (np.abs(np.cos(k * x)) > 0.3)
        out.append(float(np.sum(grab.acc[m, 1] * ref[m]) / np.sum(ref[m] ** 2)))
    return out


def gradient_ratios(dx: float, scheme: str, over: dict, layers: int = 6) -> list[float]:
    """(B P_exact)_y / (grad P_exact)_y of the dynamic part per layer (``--gradient``)."""
    from sphframe.api import prepare

    sim = prepare("still_tank", {"dx": dx, "tf": 0.01, "output.writers": [],
                                 "output.progress": False, "time.dt_s": 1e-3,
                                 **({} if scheme == "default" else {"scheme.name": scheme}),
                                 **over})
    p = sim.particles
    nf = p.n_fluid
    d = _displace(p)
    k = np.pi / WIDTH_M
    sim.advance(sim.next_dt(0.01))
    op = next(o for o in sim.ops if o.name == "pressure_projection")
    B, mask, rho = op.M, op.mask, float(sim.case["fluid"]["rho0_kg_m3"])
    x, y = p.position[:nf, 0], p.position[:nf, 1]
    dyn = AMPLITUDE_M * np.cosh(k * y) / np.cosh(k * d)
    P = rho * G * ((d - y) + np.cos(k * x) * dyn) * (mask != 0)
    rows = np.repeat(np.arange(nf), np.diff(B.indptr[:nf + 1]))
    ent = slice(0, B.indptr[nf])
    gy = np.bincount(rows, B.values[ent, 1] * P[B.indices[ent]], minlength=nf)
    gy = (gy + op.g_offset[:nf, 1]) * rho + rho * G  # the dynamic part of B P
    ref = rho * G * AMPLITUDE_M * k * np.cos(k * x) * np.sinh(k * y) / np.cosh(k * d)
    layer = np.round((d - y) / dx).astype(int)
    away = (np.abs(np.cos(k * x)) > 0.3) & (x > 0.12) & (x < WIDTH_M - 0.12)
    return [float(np.sum(gy[m] * ref[m]) / np.sum(ref[m] ** 2))
            for m in ((layer == j) & away for j in range(layers))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.0416667, 0.02, 0.01],
                    help="particle spacings [m] (each must fit the 1 m x 0.5 m block)")
    ap.add_argument("--schemes", nargs="+", default=["default", "ppe"])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a case override, as for sphframe run")
    ap.add_argument("--gradient", action="store_true",
                    help="the projection's gradient of linear theory's pressure instead")
    args = ap.parse_args(argv)
    over = {k: parse_value(v) for k, v in (a.split("=", 1) for a in args.set)}
    n = 6 if args.gradient else 4
    print("| scheme | dx [m] | layer 0 (surface) | " + " | ".join(f"layer {j}" for j in range(1, n))
          + " |")
    print("|---|---|" + "---|" * n)
    for scheme in args.schemes:
        for dx in args.dx:
            r = (gradient_ratios(dx, scheme, over) if args.gradient
                 else layer_ratios(dx, scheme, over))
            print(f"| {scheme} | {dx:g} | " + " | ".join(f"{v:.3f}" for v in r) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
