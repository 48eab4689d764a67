"""The command line: ``sphframe run | cases | plugins | plot``.

Exit codes: 0 success, 1 the run blew up (the frames so far and a last good frame are kept),
2 bad input (the message names the file, the key, the value and what is allowed).
"""

from __future__ import annotations

import argparse
import sys

from .case import parse_value
from .errors import CaseError, PluginError, RunAborted


def _overrides(args) -> dict:
    out = {}
    for flag, key in (("tf", "time.end_s"), ("dx", "particles.dx_m"), ("dt", "time.dt_s"),
                      ("out", "output.dir"), ("threads", "run.threads")):
        v = getattr(args, flag)
        if v is not None:
            out[key] = v
            if flag == "dt":   # a given step is a fixed step
                out["time.step"] = "fixed"
    for item in args.set or []:
        k, eq, v = item.partition("=")
        if not eq or not k.strip():
            raise CaseError("--set", None, f"{item!r} is not KEY=VALUE, e.g. "
                                           "--set output.interval_s=0.02")
        out[k.strip()] = parse_value(v.strip())
    return out


def cmd_run(args) -> int:
    from .api import make_output_dir, prepare
    sim = prepare(args.case, _overrides(args))
    make_output_dir(sim)
    print(f"sphframe: {sim.source}: {sim.particles.n} particles ({sim.particles.n_fluid} fluid), "
          f"{sim.step_text()}, to t = {sim.case['time']['end_s']:g} s -> {sim.out_dir}",
          file=sys.stderr)
    try:
        s = sim.run()
    except RunAborted as e:
        kept = ("frames written so far are kept, the last good state is "
                f"{sim.out_dir / 'frames' / 'particles_last_good.vtu'}"
                if "vtu" in sim.case["output"]["writers"] else
                f"summary.json and run.log are in {sim.out_dir}")
        print(f"sphframe: {e}; {kept}", file=sys.stderr)
        return 1
    where = (f"; open {sim.out_dir / 'particles.pvd'} in ParaView"
             if "vtu" in sim.case["output"]["writers"] else f"; results in {sim.out_dir}")
    print(f"sphframe: done: {s['steps']} steps in {s['wall_s']:.1f} s "
          f"({s['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s){where}", file=sys.stderr)
    return 0


def cmd_cases(args) -> int:
    from .plugins import Plugins
    reg = Plugins().cases
    width = max((len(n) for n in reg.names()), default=4)
    for e in reg.entries():
        print(f"{e.name:<{width}}  {e.doc}".rstrip())
    return 0


def cmd_plugins(args) -> int:
    from .plugins import Plugins
    pl = Plugins()
    rows = pl.describe()
    if not rows:
        print("no plugins loaded", file=sys.stderr)
        return 0
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    w2 = max(len(r[2]) for r in rows)
    for plugin, kind, name, doc in rows:
        print(f"{plugin:<{w0}}  {kind:<{w1}}  {name:<{w2}}  {doc}".rstrip())
    if pl.disabled:
        print(f"(disabled by $SPHFRAME_DISABLE_PLUGINS: {', '.join(pl.disabled)})")
    return 0


def cmd_plot(args) -> int:
    from . import plot
    return plot.main(args)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sphframe", description="Incompressible SPH for "
                                 "free-surface flows (three-step ISPH).")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a case file (or a bundled case by name)")
    r.add_argument("case", help="path to a TOML case file, or a name from `sphframe cases`")
    r.add_argument("--tf", type=float, help="end time [s] (time.end_s)")
    r.add_argument("--dx", type=float, help="particle spacing [m] (particles.dx_m)")
    r.add_argument("--dt", type=float, help="fixed time step [s] (time.dt_s, time.step = "
                   "'fixed')")
    r.add_argument("--out", help="output folder (output.dir)")
    r.add_argument("--threads", type=int, help="numba threads (run.threads)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="set any case key, e.g. --set output.interval_s=0.02 (repeatable)")
    r.set_defaults(func=cmd_run)
    sub.add_parser("cases", help="list the bundled cases").set_defaults(func=cmd_cases)
    sub.add_parser("plugins", help="list what each plugin registers").set_defaults(func=cmd_plugins)
    p = sub.add_parser("plot", help="render results to PNG (snapshots, validation plots)")
    p.add_argument("what", choices=("snapshots", "front", "hydrostatic", "energy", "vmax"),
                   help="snapshots: particles at given times; front: surge front vs "
                        "Martin & Moyce; hydrostatic: pressure vs depth; energy: E(t)/E0; "
                        "vmax: max |v| / sqrt(gH) against time (from run.log)")
    p.add_argument("results", help="a results folder written by `sphframe run`")
    p.add_argument("--times", type=float, nargs="*", metavar="T",
                   help="snapshots: times [s] to show, each as the nearest frame "
                        "(default: the first, middle and last frames)")
    p.add_argument("--reference", metavar="CSV",
                   help="front: measured points to overlay, columns T,Z ('#' starts a comment)")
    p.add_argument("--compare", nargs="+", metavar="RESULTS",
                   help="energy: more results folders to draw on the same axes")
    p.add_argument("--dpi", type=int, default=150, help="resolution of the PNG (default 150)")
    p.add_argument("-o", "--output", required=True, help="PNG file to write")
    p.set_defaults(func=cmd_plot)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CaseError as e:
        print(f"sphframe: error: {e}", file=sys.stderr)
        return 2
    except PluginError as e:
        print(f"sphframe: plugin error: {e}", file=sys.stderr)
        return 2
    except RunAborted as e:
        print(f"sphframe: {e}; frames written so far are kept, the last good state is "
              f"frames/particles_last_good.vtu", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("sphframe: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
