"""What the projection's solver settings do to the validation numbers: for each variant (of
``steps.pressure_projection`` keys, or of any dotted case key), the standing wave (period and amplitude loss against linear
theory, dx = 0.02 m, 4.5 s), the dam break (arrival at the far wall, E/E0 at 1.5 s, dx = 0.02 m,
3 s) and Martin & Moyce (mean front error, dx = 0.02 m, 0.35 s), with the CG iterations, as in
tests/test_validation.py. Never part of the tests.

    python bench/solver_settings.py --variant smoothing=0.01,coarse_cell_over_dx=0 \\
        --variant smoothing=0.01 --variant smoothing=0.03 --variant smoothing=0.1
    python bench/solver_settings.py --variant time.cfl=0.3 --variant time.cfl=0.45
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import tempfile
from pathlib import Path

import numpy as np
from martin_moyce_resolution import mean_relative_error

ROOT = Path(__file__).resolve().parent.parent
G = 9.81


def validation_module():
    """tests/test_validation.py as a module: its cases, overrides and Recorder, so a
    benchmark measures exactly what the test measures."""
    spec = importlib.util.spec_from_file_location("test_validation",
                                                  ROOT / "tests" / "test_validation.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def measure(tv, keys: dict) -> dict:
    """The three cases with ``keys``: a plain key is one of ``steps.pressure_projection``, a
    dotted one (``time.cfl``) a case key of its own."""
    import sphframe

    over = {k.replace(".", "__"): v for k, v in keys.items() if "." in k}
    over["steps__pressure_projection"] = {k: v for k, v in keys.items() if "." not in k}
    iters = "pressure_projection.iterations"
    with tempfile.TemporaryDirectory() as tmp:
        wave = tv.StandingWave(1.0, 0.5, 0.01)
        res = sphframe.run("still_tank", plugins=[wave], out=tmp + "/wave", output__writers=[],
                           output__progress=False, tf=4.5, dx=0.02, **over)
        period, decay = wave.period_and_decay()
        row = {"period_pct": (period * wave.omega / (2 * math.pi) - 1) * 100,
               "loss_pct": (1 - decay) * 100,
               "wave_its": res.summary["solver"][iters]["mean"]}
        res, rec = tv._run("dam_break", Path(tmp) / "dam", tf=3.0, dx=0.02, **over)
        hit = next((t for t, x in zip(rec.t, rec.front) if x >= 3.22), math.nan)
        e = res.summary["energy"]
        i15 = int(np.argmin(np.abs(np.array(e["t_s"]) - 1.5)))
        row.update(arrival=hit * math.sqrt(G / 0.6), e15=e["E_over_E0"][i15],
                   max_e=e["max_E_over_E0"], dam_its=res.summary["solver"][iters]["mean"],
                   dam_steps=res.summary["steps"])
        res, rec = tv._run("martin_moyce", Path(tmp) / "mm", tf=0.35, dx=0.02, **over)
        blk = res.case["fluid"]["blocks"][0]
        a = blk["hi_m"][0] - blk["lo_m"][0]
        T, Z = np.array(rec.t) * np.sqrt(2 * G / a), np.array(rec.front) / a
        row["mm_err_pct"] = 100 * mean_relative_error(T, Z)[0]
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", action="append", required=True, metavar="KEY=V[,KEY=V]",
                    help="one variant: steps.pressure_projection keys, or dotted case keys "
                         "(time.cfl=0.45)")
    args = ap.parse_args(argv)
    from sphframe.case import parse_value

    tv = validation_module()
    print("| variant | wave period vs theory | amplitude lost per period | wave CG its "
          "| dam break arrival | E/E0 at 1.5 s | max E/E0 | dam break CG its | dam break steps "
          "| M&M error |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for v in args.variant:
        keys = {k: parse_value(x) for k, x in (kv.split("=", 1) for kv in v.split(","))}
        r = measure(tv, keys)
        print(f"| {v} | {r['period_pct']:+.2f} % | {r['loss_pct']:.2f} % | {r['wave_its']:.1f} "
              f"| {r['arrival']:.3f} | {r['e15']:.3f} | {r['max_e']:.4f} | {r['dam_its']:.1f} "
              f"| {r['dam_steps']} | {r['mm_err_pct']:.2f} % |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
