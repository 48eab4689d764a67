"""Numbers for docs/validation.md that used to be strict xfails: what the paper's scheme and the
plain projection give where the default meets the test (issue #32).

    python bench/scheme_numbers.py still_paper      # the paper's still tank, dx = 0.02 m, 2 s
    python bench/scheme_numbers.py martin_moyce     # Martin & Moyce front, dx = 0.02 m, 0.35 s
    python bench/scheme_numbers.py free_fall        # a block in free fall, 0.1 s
    python bench/scheme_numbers.py dam_break_steps  # the default's steps, dx = 0.01 m, 1.5 s
    python bench/scheme_numbers.py martin_moyce --schemes default paper projection

Each measures exactly what the test in tests/test_validation.py measures (its Recorder, cases
and overrides are imported from there); the standing wave's numbers come from
bench/standing_wave.py. Prints a Markdown table. Never part of the test run.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from solver_settings import validation_module

G = 9.81

SCHEMES = {"default": {}, "projection": {"scheme.name": "projection"},
           "ppe": {"scheme.name": "ppe"}}


def _keys(over):
    return {k.replace(".", "__"): v for k, v in over.items()}


def still_paper(tv, scheme):
    with tempfile.TemporaryDirectory() as tmp:
        res, rec = tv._run("still_tank_paper", Path(tmp), tf=2.0)
    t = np.array(rec.t)
    late = np.array(rec.vmax)[t >= 1.0].max() / np.sqrt(G * 0.5)
    ratio = tv._bottom_layer(res)[0] / (1000.0 * G * 0.5)
    return {"max |v|/sqrt(gH), 1-2 s": f"{late:.4f}", "bottom p/(rho g H)": f"{ratio:.4f}",
            "steps": res.summary["steps"]}


def martin_moyce(tv, scheme):
    over = tv.PAPER_MM if scheme == "paper" else SCHEMES[scheme]
    with tempfile.TemporaryDirectory() as tmp:
        res, rec = tv._run("martin_moyce", Path(tmp), dx=0.02, tf=0.35, **_keys(over))
    blk = res.case["fluid"]["blocks"][0]
    a = blk["hi_m"][0] - blk["lo_m"][0]
    T = np.array(rec.t) * np.sqrt(2 * G / a)
    Z = np.array(rec.front) / a
    ref = np.loadtxt(tv.DATA / "martin_moyce_1952_n2_a2.25in.csv", delimiter=",", comments="#")
    sel = (ref[:, 0] >= 0.5) & (ref[:, 0] <= 2.5)
    Zs = np.interp(ref[sel, 0], T, Z)
    err = np.mean(np.abs(Zs - ref[sel, 1]) / ref[sel, 1])
    bias = np.mean((Zs - ref[sel, 1]) / ref[sel, 1])
    return {"mean |error|": f"{100 * err:.1f} %", "mean signed error": f"{100 * bias:+.1f} %",
            "steps": res.summary["steps"]}


def free_fall(tv, scheme):
    t = 0.1
    over = ({"scheme.name": "paper", "time.step": "fixed", "time.dt_s": 5e-4}
            if scheme == "paper" else SCHEMES[scheme])
    with tempfile.TemporaryDirectory() as tmp:
        res, _ = tv._run("still_tank", Path(tmp), tf=t, **_keys({**tv.FREE_FALL, **over}))
    p = res.particles
    nf = p.n_fluid
    vy = p.velocity[:nf, 1] / (-G * t)
    return {"v_y/(-g t) min..max": f"{vy.min():.4f}..{vy.max():.4f}",
            "max |v_x|/(g t)": f"{np.abs(p.velocity[:nf, 0]).max() / (G * t):.2e}",
            "max |P| (Pa)": f"{np.abs(p.pressure[:nf]).max():.3g}"}


def dam_break_steps(tv, scheme):
    with tempfile.TemporaryDirectory() as tmp:
        res, rec = tv._run("dam_break", Path(tmp), dx=0.01, tf=1.5, **_keys(SCHEMES[scheme]))
    return {"status": res.summary["status"], "steps": res.summary["steps"],
            "max E/E0": f"{max(rec.energy):.4f}", "outside": max(rec.outside)}


RUNS = {"still_paper": (still_paper, ["paper"]), "martin_moyce": (martin_moyce, ["projection"]),
        "free_fall": (free_fall, ["projection"]), "dam_break_steps": (dam_break_steps,
                                                                      ["default"])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", choices=list(RUNS))
    ap.add_argument("--schemes", nargs="+", default=None,
                    choices=["default", "paper", "projection", "ppe"])
    args = ap.parse_args(argv)
    tv = validation_module()
    fn, schemes = RUNS[args.run]
    rows = []
    for scheme in args.schemes or schemes:
        t0 = time.perf_counter()
        out = fn(tv, scheme)
        rows.append((scheme, out, time.perf_counter() - t0))
    keys = list(rows[0][1])
    print(f"{args.run}\n")
    print("| scheme | " + " | ".join(keys) + " | wall (s) |")
    print("|---" * (len(keys) + 2) + "|")
    for scheme, out, wall in rows:
        print(f"| {scheme} | " + " | ".join(str(out[k]) for k in keys) + f" | {wall:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
