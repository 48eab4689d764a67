"""Validation study: mechanical energy of the fluid in the dam break, per scheme configuration.

E = sum_i m_i (|v_i|^2 / 2 + g y_i) over the fluid particles, divided by its initial value
(the column's potential energy), every 0.1 s, from a ``sphframe_step_end`` hook. Viscosity,
XSPH and the impacts dissipate; a configuration whose E grows is putting energy in. The last
column of each line is the largest particle speed [m/s] at that time.

    python bench/dam_break_energy.py                                   # the bundled dam break
    python bench/dam_break_energy.py --label corrected \\
        --set scheme.pressure_gradient='"corrected"'

``--set`` takes the same dotted keys and TOML values as ``sphframe run --set``. A run that
aborts (a particle leaves the domain, NaN) prints the cause and the series up to that point.
Never part of the test run.
"""

from __future__ import annotations

import argparse
import sys
import tempfile

import numpy as np

import sphframe
from sphframe.case import parse_value


class Energy:
    """Records (t [s], E/E0, max |v| [m/s]) every ``every_s`` seconds of simulated time."""

    def __init__(self, every_s: float = 0.1):
        self.every_s = every_s
        self.rows = []
        self._next = 0.0
        self._e0 = None

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        p = sim.particles
        nf = p.n_fluid
        g = float(np.linalg.norm(sim.ctx.gravity_m_s2))
        height = p.position[:nf, -1]
        if self._e0 is None:
            self._e0 = float(np.sum(p.mass[:nf] * g * height))
        if sim.t + 1e-12 < self._next:
            return
        self._next += self.every_s
        v2 = np.sum(p.velocity[:nf] ** 2, axis=1)
        e = float(np.sum(p.mass[:nf] * (0.5 * v2 + g * height)))
        self.rows.append((sim.t, e / self._e0, float(np.sqrt(v2.max()))))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default="dam_break")
    ap.add_argument("--dx", type=float, default=None)
    ap.add_argument("--label", default="bundled")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    over = {}
    for s in args.sets:
        key, _, value = s.partition("=")
        over[key.strip().replace(".", "__")] = parse_value(value.strip())
    if args.dx:
        over["dx"] = args.dx
    rec = Energy()
    status = "ran to the end"
    with tempfile.TemporaryDirectory() as out:
        try:
            sphframe.run(args.case, plugins=[rec], out=out, output__writers=[],
                         output__progress=False, **over)
        except sphframe.RunAborted as e:
            status = f"aborted: {e}"
    print(f"{args.label}: " + " ".join(f"{t:.1f}:{e:.3f}/{v:.1f}" for t, e, v in rec.rows))
    print(f"{args.label}: {status}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
