"""Validation study: the Martin & Moyce surge front against resolution, sphframe and a peer.

The issue's figure is the mean relative error of Z(T) against Martin & Moyce (1952), a = 2.25 in,
over the reference points with 0.5 <= T <= 2.5 (T = t sqrt(2g/a), Z = x_front/a). This script
runs the bundled ``martin_moyce`` case to t = 0.34 s (T = 2.75) at several particle spacings,
with the paper's scheme (dt = 0.025 dx s/m, the case's 2.5e-4 s at dx = 0.01 m) and with the
default scheme (adaptive dt), and, when the peer is installed, the same
column in SPlisHSPlasH 2.19 (DFSPH, volume-map walls) with particle diameter = dx, so that both
codes are measured side by side on the same machine in the same run.

    python bench/martin_moyce_resolution.py                     # dx = 0.02, 0.01, 0.005
    python bench/martin_moyce_resolution.py --dx 0.02 --no-peer --schemes default

The peer is SPlisHSPlasH from PyPI in ``.peer-splish/``, installed as ``bench/bench_peers.sh``
does it: ``python3 -m venv .peer-splish && .peer-splish/bin/pip install pysplishsplash==2.19.0``.
Its block filler puts the first particle one diameter from the wall, so its block is widened by one diameter to
hold the same 30 x 60 particles at dx = 0.01 m, and its front is measured as a displacement from
its own initial front (Z = 1 + (x_f(t) - x_f(0))/a); sphframe's x_f(0) is a, so the two
measures coincide for it. Writes bench/results/martin_moyce_resolution.json and
docs/img/martin_moyce_resolution.png, prints a Markdown table. Never part of the test run.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
REF = ROOT / "tests" / "data" / "martin_moyce_1952_n2_a2.25in.csv"
A_M, H0_M, G = 0.3, 0.6, 9.81
END_S = 0.34
WINDOW = (0.5, 2.5)


def reference():
    ref = np.loadtxt(REF, delimiter=",", comments="#")
    return ref[:, 0], ref[:, 1]


def mean_relative_error(T, Z):
    """Mean |Z_sim - Z_ref| / Z_ref over the reference points inside WINDOW (linear
    interpolation of the simulated series at the reference times)."""
    rT, rZ = reference()
    sel = (rT >= WINDOW[0]) & (rT <= WINDOW[1])
    Zs = np.interp(rT[sel], T, Z)
    return float(np.mean(np.abs(Zs - rZ[sel]) / rZ[sel])), Zs.tolist()


def run_sphframe(dx, scheme):
    import sphframe
    from front import Front

    rec = Front()
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        steps = {"dt": 0.025 * dx} if scheme == "paper" else {}
        res = sphframe.run("martin_moyce", plugins=[rec], dx=dx, tf=END_S, out=out,
                           scheme__name=scheme, output__writers=[], output__progress=False,
                           **steps)
        wall = time.perf_counter() - t0
    T = np.array([0.0] + rec.t) * np.sqrt(2 * G / A_M)
    Z = np.array([A_M] + rec.x) / A_M
    return T, Z, {"particles": res.summary["fluid_particles"], "wall_s": wall}


def run_peer(dx, venv):
    splash = venv / "bin" / "splash"
    unitbox = venv / "bin" / "data" / "models" / "UnitBox.obj"
    scene = json.loads((HERE / "peers" / "splishsplash_martin_moyce_2d.json").read_text())
    r = 0.5 * dx
    scene["Configuration"]["particleRadius"] = r
    scene["Configuration"]["stopAt"] = END_S
    fps = scene["Configuration"]["dataExportFPS"]
    body = scene["RigidBodies"][0]
    body["geometryFile"] = str(unitbox)
    body["mapResolution"] = [int(round(0.6 / dx)), int(round(0.3 / dx)), 1]
    scene["FluidBlocks"][0]["end"] = [A_M + dx, H0_M + dx, 0.5]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scene.json"
        path.write_text(json.dumps(scene))
        env = dict(os.environ, OMP_NUM_THREADS="2",
                   LD_PRELOAD="/lib/x86_64-linux-gnu/libGLdispatch.so.0")  # peers.md
        t0 = time.perf_counter()
        proc = subprocess.run([str(splash), "--no-gui", "--no-cache", "--output-dir", tmp,
                               str(path)], capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"SPlisHSPlasH failed:\n{proc.stdout[-1500:]}{proc.stderr[-1500:]}")
        import meshio

        frames = {}
        for f in (Path(tmp) / "vtk").glob("ParticleData_Fluid_*.vtk"):
            frames[int(re.findall(r"_(\d+)\.vtk$", f.name)[0])] = f
        t, x, n = [], [], 0
        for k in sorted(frames):
            pts = meshio.read(frames[k]).points
            n = len(pts)
            t.append((k - 1) / fps)
            x.append(pts[:, 0].max())
    x = np.array(x)
    T = np.array(t) * np.sqrt(2 * G / A_M)
    Z = 1.0 + (x - x[0]) / A_M
    return T, Z, {"particles": n, "wall_s": wall}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=float, nargs="*", default=[0.02, 0.01, 0.005])
    ap.add_argument("--no-peer", action="store_true", help="sphframe only")
    ap.add_argument("--schemes", nargs="+", default=["paper", "default"],
                    help="sphframe's registered schemes to run")
    ap.add_argument("--peer-venv", default=os.environ.get("PEER_VENV", str(ROOT / ".peer-splish")))
    args = ap.parse_args(argv)
    venv = Path(args.peer_venv)
    peer = not args.no_peer and (venv / "bin" / "splash").exists()
    if not args.no_peer and not peer:
        print(f"peer not found in {venv}; sphframe only (install it: python3 -m venv "
              f".peer-splish && .peer-splish/bin/pip install pysplishsplash==2.19.0)",
              file=sys.stderr)

    rows, curves = [], []
    for dx in args.dx:
        runs = [(f"sphframe, {name}", lambda d, name=name: run_sphframe(d, name))
                for name in args.schemes]
        runs += [("SPlisHSPlasH DFSPH", lambda d: run_peer(d, venv))] if peer else []
        for code, fn in runs:
            T, Z, info = fn(dx)
            err, Zs = mean_relative_error(T, Z)
            rows.append({"code": code, "dx_m": dx, "mean_relative_error": err, "Z_at_ref_T": Zs,
                         **info})
            curves.append((code, dx, T, Z))
            print(f"{code}, dx = {dx}: mean relative error {100 * err:.1f} %", file=sys.stderr)
    rT, rZ = reference()
    sel = (rT >= WINDOW[0]) & (rT <= WINDOW[1])
    out = {"reference": REF.name, "window_T": WINDOW, "reference_T": rT[sel].tolist(),
           "reference_Z": rZ[sel].tolist(), "rows": rows,
           "command": "python bench/martin_moyce_resolution.py " + " ".join(argv or sys.argv[1:])}
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "martin_moyce_resolution.json").write_text(json.dumps(out, indent=2) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.2))
    styles = {f"sphframe, {name}": style for name, style in zip(args.schemes, ("-", "-.", ":"))}
    styles["SPlisHSPlasH DFSPH"] = "--"
    shades = {dx: c for dx, c in zip(sorted(args.dx, reverse=True), ("C0", "C1", "C2", "C4"))}
    for code, dx, T, Z in curves:
        m = T <= 2.75
        ax.plot(T[m], Z[m], styles[code], color=shades[dx], lw=1.3, label=f"{code}, dx = {dx:g} m")
    Tl = np.linspace(0, 1.0, 20)
    ax.plot(Tl, 1 + 2 * Tl, "k:", lw=1, label="ideal (Ritter): Z = 1 + 2T")
    ax.plot(rT[rT <= 2.75], rZ[rT <= 2.75], "o", mfc="none", mec="C3", ms=7,
            label="Martin & Moyce (1952), a = 2.25 in")
    ax.axvspan(*WINDOW, color="0.9", zorder=0)
    ax.set_xlim(0, 2.75)
    ax.set_ylim(0.9, 3.3)
    ax.set_xlabel(r"T = t $\sqrt{2g/a}$  [-]")
    ax.set_ylabel(r"Z = $x_{front}$ / a  [-]")
    ax.set_title("surge front against resolution (grey: the compared window)", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(ROOT / "docs" / "img" / "martin_moyce_resolution.png", dpi=130)

    print("| code | dx (m) | fluid particles | Z at T = " +
          ", ".join(f"{t:.2f}" for t in rT[sel]) + " | mean relative error | wall (s) |")
    print("|---|---|---|---|---|---|")
    print("| Martin & Moyce (1952) | — | — | " + ", ".join(f"{z:.3f}" for z in rZ[sel]) +
          " | — | — |")
    for r in rows:
        print(f"| {r['code']} | {r['dx_m']:g} | {r['particles']} | " +
              ", ".join(f"{z:.3f}" for z in r["Z_at_ref_T"]) +
              f" | {100 * r['mean_relative_error']:.1f} % | {r['wall_s']:.0f} |")


if __name__ == "__main__":
    main()
