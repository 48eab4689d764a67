"""What a rheology law costs: a user's law from its own package against a built-in one.

    python bench/rheology_cost.py [--dx 0.01] [--tf 0.3] [--repeat 2]

1. The law alone: ``viscosity(gamma_dot, out)`` on as many shear rates as the dam break at
   ``--dx`` has particles (log-uniform over 1e-4..1e4 1/s), timed over 2 000 calls, for the
   built-in ``bingham`` and the external ``casson`` (docs/examples/sphframe_casson).
2. The dam break at ``--dx`` to ``--tf`` with each law (a weak yield stress, so that the
   explicit viscous limit never decides the step), alternating, ``--repeat`` times each:
   stepping time per step.

Never part of the tests. Results: bench/results/rheology_cost.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "examples" / "sphframe_casson"))

import importlib.metadata  # noqa: E402

import sphframe  # noqa: E402
import sphframe_casson  # noqa: E402
from sphframe.plugins import Plugins  # noqa: E402

# installed (pip install docs/examples/sphframe_casson): found by its entry point; else passed
EXTRA = () if importlib.metadata.entry_points(group="sphframe", name="casson") else (
    sphframe_casson,)

LAWS = {"bingham": {"law": "bingham", "tau_y_Pa": 0.01, "mu_p_Pa_s": 1e-3, "m_s": 1.0},
        "casson": {"law": "casson", "tau_y_Pa": 0.01, "mu_inf_Pa_s": 1e-3, "m_s": 1.0}}


def law_alone(n: int, calls: int = 2000) -> dict:
    gamma = np.logspace(-4, 4, n)
    np.random.default_rng(1).shuffle(gamma)
    out = np.empty(n)
    reg = Plugins(extra=EXTRA, entry_points=True).rheology
    res = {}
    for name, table in LAWS.items():
        law = reg.get(name)(params={k: v for k, v in table.items() if k != "law"})
        law.viscosity(gamma, out)           # compiled (or loaded from the cache) first
        t0 = time.perf_counter()
        for _ in range(calls):
            law.viscosity(gamma, out)
        res[name] = (time.perf_counter() - t0) / calls
    return res


def in_the_dam_break(dx: float, tf: float, repeat: int) -> dict:
    times = {name: [] for name in LAWS}
    steps = {}
    for _ in range(repeat):
        for name, table in LAWS.items():
            with tempfile.TemporaryDirectory() as tmp:
                res = sphframe.run("dam_break", plugins=list(EXTRA), dx=dx, tf=tf,
                                   threads=2, out=f"{tmp}/r", rheology=table,
                                   output__writers=[], output__progress=False)
            s = res.summary
            steps[name] = s["steps"]
            times[name].append(s["stepping_s"] / s["steps"])
    return {name: {"steps": steps[name], "s_per_step": t, "median_s_per_step":
                   statistics.median(t)} for name, t in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.01)
    ap.add_argument("--tf", type=float, default=0.3)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    n = sphframe.prepare("dam_break", {"dx": args.dx}).particles.n
    alone = law_alone(n)
    for name, s in alone.items():
        print(f"{name}: {s * 1e6:.1f} us a call on {n:,} shear rates")
    run = in_the_dam_break(args.dx, args.tf, args.repeat)
    for name, r in run.items():
        print(f"dam break dx = {args.dx:g} m to {args.tf:g} s with {name}: {r['steps']} steps, "
              + ", ".join(f"{t * 1e3:.1f}" for t in r["s_per_step"]) + " ms a step")
    out = ROOT / "bench" / "results" / "rheology_cost.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"particles": n, "law_alone_s": alone, "dam_break": run},
                              indent=1) + "\n")


if __name__ == "__main__":
    main()
