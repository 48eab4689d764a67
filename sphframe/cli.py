"""The command line: ``sphframe run | check | sweep | cases | schemes | plugins | paraview | plot``.

Exit codes (also in docs/user-guide.md):

* 0 the run completed;
* 1 the run stopped on an error: the physics blew up, a plugin raised, a file could not be
  written (summary.json gives the cause; the frames so far and a last good frame are kept);
* 2 bad input (the message names the file, the key, the value and what is allowed);
* 130 / 143 stopped by SIGINT (Ctrl-C) / SIGTERM after a frame, a checkpoint and
  summary.json were written: ``sphframe run --resume RUN_DIR`` continues it.

``sphframe sweep``: 0 every member completed, 1 one did not (sweep.nc is written either
way), 2 bad input (nothing runs).
"""

from __future__ import annotations

import argparse
import sys

from .case import parse_value
from .errors import CaseError, PluginError, PluginFailed, RunAborted, RunInterrupted


def _overrides(args) -> dict:
    out = {}
    for flag, key in (("tf", "time.end_s"), ("dx", "particles.dx_m"), ("dt", "time.dt_s"),
                      ("out", "output.dir"), ("threads", "run.threads")):
        v = getattr(args, flag)
        if v is not None:
            out[key] = v
            if flag == "dt":   # a given step is a fixed step
                out["time.step"] = "fixed"
    out.update(_set_overrides(args))
    return out


def _set_overrides(args) -> dict:
    """The ``--set KEY=VALUE`` items as dotted keys."""
    out = {}
    for item in args.set or []:
        k, v = _key_and_text(item, "--set", "KEY=VALUE", "output.interval_s=0.02")
        out[k] = parse_value(v)
    return out


def _key_and_text(item: str, flag: str, form: str, example: str) -> tuple[str, str]:
    """``KEY=TEXT`` split at its first ``=``, both stripped; CaseError naming ``flag`` else."""
    k, eq, v = item.partition("=")
    if not eq or not k.strip():
        raise CaseError(flag, None, f"{item!r} is not {form}, e.g. {flag} {example}")
    return k.strip(), v.strip()


def _start_message(sim, t_s: float) -> None:
    """The line that starts a run (or a resumed one, from ``t_s`` [s])."""
    print(f"sphframe: {sim.source}: {sim.particles.n} particles ({sim.particles.n_fluid} fluid), "
          f"{sim.step_text()}, from t = {t_s:g} to {sim.case['time']['end_s']:g} s -> "
          f"{sim.out_dir}", file=sys.stderr)


def _failed_at_setup(case, source, out_dir, error) -> None:
    """summary.json for a run whose set-up failed in a plugin."""
    from .fileio import write_json
    write_json(out_dir / "summary.json", {"case": case["case"]["name"], "source": source,
                                          "status": "failed", "cause": str(error),
                                          "steps": 0})


def _writes_vtu(case) -> bool:
    return any(w["type"] == "vtu" for w in case["writers"].values())


def cmd_run(args) -> int:
    from pathlib import Path

    from . import rundir
    from .api import load_case, resume_simulation
    from .scheduler import Simulation
    if args.resume:
        given = [f"--{k}" for k in ("tf", "dx", "dt", "out", "set", "overwrite")
                 if getattr(args, k)] + (["a case"] if args.case else [])
        if given:
            raise CaseError("--resume", None, f"continues the run as it was set up; it takes no "
                                              f"{', '.join(given)} (only --threads)")
        sim, ckpt = resume_simulation(args.resume, threads=args.threads)   # restored
    else:
        if not args.case:
            raise CaseError("sphframe run", None, "give a case file or bundled case name, or "
                                                  "--resume RUN_DIR")
        case, plugins, source = load_case(args.case, _overrides(args))
        out_dir = Path(case["output"]["dir"])
        rundir.check(out_dir, source, args.overwrite)   # refuse early, write nothing yet
        try:
            sim = Simulation(case, plugins, source)     # a bad case is refused here too
        except PluginFailed as e:   # a crash, not bad input: it gets a record of its own
            rundir.claim(out_dir, source, args.overwrite, case["case"]["name"])
            _failed_at_setup(case, source, out_dir, e)
            raise
        rundir.claim(out_dir, source, args.overwrite, case["case"]["name"])
        ckpt = None
    _start_message(sim, sim.t)
    try:
        s = sim.run(resume=ckpt)
    except RunAborted as e:
        kept = ("frames written so far are kept, the last good state is "
                f"{sim.out_dir / 'frames' / 'particles_last_good.vtu'}"
                if _writes_vtu(sim.case) else
                f"summary.json and run.log are in {sim.out_dir}")
        print(f"sphframe: {e}; {kept}", file=sys.stderr)
        return 1
    except PluginFailed as e:
        print(f"sphframe: error: {e}; frames written so far are kept; summary.json and "
              f"run.log are in {sim.out_dir}", file=sys.stderr)
        return 1
    except RunInterrupted as e:
        print(f"sphframe: {e}", file=sys.stderr)
        return 128 + e.signal_number
    where = (f"; open {sim.out_dir / 'particles.pvd'} in ParaView"
             if _writes_vtu(sim.case) else f"; results in {sim.out_dir}")
    print(f"sphframe: done: {s['steps']} steps in {s['wall_s']:.1f} s "
          f"({s['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s){where}", file=sys.stderr)
    return 0


def cmd_sweep(args) -> int:
    from .sweeps import parse_values, sweep
    vary = {}
    for item in args.vary:
        k, v = _key_and_text(item, "--vary", "KEY=V1,V2,...", "particles.dx_m=0.02,0.01")
        if k in vary:
            raise CaseError("--vary", k, "is varied twice")
        vary[k] = parse_values(v, f"--vary {k}")
    if args.dry_run:
        from .sweeps import check
        pl, bad, root = check(args.case, vary, zipped=args.zip, out=args.out,
                              overrides=_set_overrides(args))
        print(f"sweep: {len(pl.members)} members ({', '.join(pl.dims)}) -> {root}")
        for m in pl.members:
            what = ", ".join(f"{k} = {v!r}" for k, v in m.values.items())
            print(f"  {m.folder}: {what}" + (f"\n    invalid: {bad[m.folder]}"
                                             if m.folder in bad else ""))
        return 2 if bad else 0
    ds = sweep(args.case, vary, zipped=args.zip, out=args.out, scheduler=args.scheduler,
               workers=args.workers, threads=args.threads, overrides=_set_overrides(args),
               overwrite=args.overwrite)
    return 0 if all(s == "completed" for s in ds.status.values.ravel()) else 1


def cmd_check(args) -> int:
    from .api import load_case
    from .scheduler import Simulation
    from . import rundir
    case, plugins, source = load_case(args.case, _overrides(args))
    sim = Simulation(case, plugins, source)
    try:
        replaces = rundir.check(sim.out_dir, source, args.overwrite)
    except CaseError as e:    # the case is fine, but `sphframe run` would refuse its folder
        raise CaseError(e.source, e.key, f"the case is valid, but `sphframe run` would "
                        f"refuse its output folder: {e.detail}") from None
    then = " (an earlier run there is replaced)" if replaces else ""
    print(f"sphframe: {source}: valid: {sim.particles.n} particles ({sim.particles.n_fluid} "
          f"fluid), {sim.step_text()}, to t = {case['time']['end_s']:g} s -> {sim.out_dir}"
          f"{then}", file=sys.stderr)
    return 0


def cmd_warmup(args) -> int:
    from . import warmup
    if args.jobs is not None and args.jobs < 1:
        print(f"sphframe: error: --jobs: {args.jobs}: needs 1 or more", file=sys.stderr)
        return 2
    warmup.warmup(args.jobs, say=lambda m: print(m, file=sys.stderr, flush=True))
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
    if args.name:
        return _plugin_detail(pl, args.name)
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
    print("(`sphframe plugins NAME` shows one item's parameters)")
    return 0


def cmd_schemes(args) -> int:
    from .plugins import Plugins
    pl = Plugins()
    if args.name:
        return _scheme_detail(pl, args.name)
    reg = pl.schemes
    width = max((len(n) for n in reg.names()), default=4)
    for e in reg.entries():
        print(f"{e.name:<{width}}  {e.doc}".rstrip())
    print("(`sphframe schemes NAME` shows every step of one scheme with every value)")
    return 0


def _scheme_detail(pl, name: str) -> int:
    """Every step of the scheme ``name``, in order, with every resolved value; a value the
    scheme sets is marked with the plugin default it replaces."""
    import inspect
    import textwrap

    from .case import scheme_values, toml_value
    from .params import REQUIRED, suggest
    if name not in pl.schemes:
        raise CaseError("sphframe schemes", None, f"no scheme is registered as {name!r}"
                        f"{suggest(name, pl.schemes.names())}; known: "
                        f"{', '.join(pl.schemes.names())}")
    entry = next(e for e in pl.schemes.entries() if e.name == name)
    values = scheme_values(pl, name)

    def rows(table, indent="    "):
        width = max((len(k) for k in table), default=0)
        for key, (value, default, *_) in table.items():
            text = ("(required)" if value is REQUIRED else "(none: set by the case)"
                    if value is None else toml_value(value))
            note = ("" if value == default or default is REQUIRED
                    else f"   # this scheme's; the plugin default is {toml_value(default)}")
            print(f"{indent}{key:<{width}} = {text}{note}")

    print(f"{name}: {entry.doc}")
    print(f"  from plugin '{entry.plugin}'; a case runs it with scheme.name = {name!r}"
          + (" (or naming no scheme)" if name == "default" else ""))
    if values["shared"]:
        print("\n[scheme]  values that several steps read, set once here:")
        rows({k: v[:2] for k, v in values["shared"].items()})
        for key, (_, _, steps) in values["shared"].items():
            print(f"    ({key}: read by {', '.join(steps)})")
    print("\none time step, in order:")
    for n, (step, table) in enumerate(values["steps"], 1):
        doc = (inspect.getdoc(pl.operators.get(step)) or "").split("\n\n")[0]
        print(textwrap.fill(" ".join(doc.split()), width=96,
                            initial_indent=f"\n{n}. [steps.{step}]  ", subsequent_indent="   "))
        if table:
            rows(table)
        else:
            print("    (no parameters)")
    if values["boundaries"]:
        for btype, table in values["boundaries"].items():
            print(f"\n[boundaries.<name>] of type '{btype}', as this scheme sets them:")
            rows({k: v for k, v in table.items() if v[0] is not REQUIRED})
    others = [b for b in pl.boundaries.names() if b not in values["boundaries"]]
    if others:
        print(f"\nboundaries of type {', '.join(others)}: their own defaults")
    print("\n(what each key means: `sphframe plugins NAME` for a step or boundary; a case "
          "file's table sets any of them)")
    return 0


def _plugin_detail(pl, name: str) -> int:
    """Everything registered under ``name``: its description and declared parameters (the
    declarations that validate the case file)."""
    import inspect

    from .params import suggest
    found = [(kind, reg, e) for kind, reg in pl.registries.items() for e in reg.entries()
             if e.name == name]
    if not found:
        every = sorted({e.name for reg in pl.registries.values() for e in reg.entries()})
        raise CaseError("sphframe plugins", None, f"nothing is registered as {name!r}"
                                                  f"{suggest(name, every)}; see `sphframe plugins`")
    tables = {"operators": f"[steps.{name}]", "boundaries": f"[boundaries.{name}]",
              "writers": f"[writers.{name}]", "rheology": "[rheology]",
              "gauges": f'[gauges.<any name>] type = "{name}"'}
    for kind, reg, e in found:
        print(f"{name}: {reg.what} ({kind}), from plugin '{e.plugin}'")
        doc = inspect.getdoc(e.obj) if not isinstance(e.obj, (str, bytes)) else ""
        if kind == "cases":
            print(f"  {e.doc}\n  file: {e.obj}")
            continue
        if kind == "schemes":
            print(f"  {e.doc}\n  steps: {', '.join(e.obj.steps)}")
            if e.obj.shared:
                print("  [scheme] values: "
                      + ", ".join(f"{k} = {v!r}" for k, v in e.obj.shared.items()))
            for step, table in e.obj.step_params.items():
                print(f"  [steps.{step}] defaults: "
                      + ", ".join(f"{k} = {v!r}" for k, v in table.items()))
            for btype, table in e.obj.boundary_params.items():
                print(f"  [boundaries.<name>] of type '{btype}' defaults: "
                      + ", ".join(f"{k} = {v!r}" for k, v in table.items()))
            print(f"  (every step with every value: `sphframe schemes {name}`)")
            continue
        for line in (doc or e.doc).splitlines():
            print(f"  {line}".rstrip())
        params = getattr(e.obj, "params", {}) or {}
        shared = getattr(e.obj, "shared_params", {}) or {}
        if shared:
            print("  values shared with other steps ([scheme], set once for all of them):")
            width = max(len(k) for k in shared)
            for key, p in shared.items():
                print(f"    {key:<{width}}  default {p.default!r}; {p.describe()}")
                print(f"    {'':<{width}}  {p.doc}")
        if not params:
            print("  parameters: none")
            continue
        print(f"  parameters ({tables.get(kind, kind)}):")
        width = max(len(k) for k in params)
        by_scheme = _scheme_defaults(pl, kind, name)
        for key, p in params.items():
            default = repr(p.default)
            print(f"    {key:<{width}}  default {default}; {p.describe()}")
            if key in by_scheme:
                print(f"    {'':<{width}}  schemes set: {by_scheme[key]}")
            print(f"    {'':<{width}}  {p.doc}")
        if by_scheme:
            print("  (a case runs the default of its scheme.name, 'default' if it names none; "
                  "a key it sets wins)")
    return 0


def _scheme_defaults(pl, kind: str, name: str) -> dict[str, str]:
    """For a step or boundary type ``name``: key -> "scheme = value, ..." for every named
    scheme that sets that key's default (plugin default <- scheme <- case file)."""
    attr = {"operators": "step_params", "boundaries": "boundary_params"}.get(kind)
    out: dict[str, list[str]] = {}
    if attr is None:
        return {}
    for s in pl.schemes.entries():
        for key, value in getattr(s.obj, attr).get(name, {}).items():
            out.setdefault(key, []).append(f"{s.name} = {value!r}")
    return {k: ", ".join(v) for k, v in out.items()}


def cmd_plot(args) -> int:
    from . import plot
    return plot.main(args)


def cmd_paraview(args) -> int:
    from importlib.resources import files

    from .fileio import write_text
    from .results import open_run

    run = open_run(args.results)     # a CaseError (exit 2) if it is no results folder
    if not (run.folder / "particles.pvd").is_file():
        raise CaseError(str(run.folder / "particles.pvd"), None,
                        "no frames to show: run with output.writers = [\"vtu\"]")
    target = run.folder / "paraview_scene.py"
    write_text(target, files("sphframe").joinpath("paraview_scene.py").read_text())
    print(f"sphframe: wrote {target}\n"
          f"  open it:  paraview --script={target}\n"
          f"  or:       pvpython {target} --screenshot view.png   (headless: xvfb-run -a)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sphframe", description="Incompressible SPH for "
                                 "free-surface flows (three-step ISPH).")
    from . import __version__
    ap.add_argument("--version", action="version", version=f"sphframe {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a case file (or a bundled case by name)")
    r.add_argument("case", nargs="?",
                   help="path to a TOML case file, or a name from `sphframe cases`")
    r.add_argument("--tf", type=float, help="end time [s] (time.end_s)")
    r.add_argument("--dx", type=float, help="particle spacing [m] (particles.dx_m)")
    r.add_argument("--dt", type=float, help="fixed time step [s] (time.dt_s, time.step = "
                   "'fixed')")
    r.add_argument("--out", help="output folder (output.dir)")
    r.add_argument("--threads", type=int, help="numba threads (run.threads)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="set any case key, e.g. --set output.interval_s=0.02 (repeatable)")
    r.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run in the output folder (cleared first)")
    r.add_argument("--resume", metavar="RUN_DIR",
                   help="continue a stopped run from its newest checkpoint")
    r.set_defaults(func=cmd_run)
    w = sub.add_parser("sweep", help="run a case for every combination of the values of some "
                       "keys, on Dask (a local cluster, or --scheduler), gathered in "
                       "sweep.nc; exit 1 if a member did not complete")
    w.add_argument("case", help="path to a TOML case file, or a name from `sphframe cases`")
    w.add_argument("--vary", action="append", required=True, metavar="KEY=V1,V2,...",
                   help="a case key and its values, e.g. --vary particles.dx_m=0.02,0.01 "
                        "(repeatable: the Cartesian product of all)")
    w.add_argument("--zip", action="store_true",
                   help="take the --vary values side by side instead of every combination "
                        "(as many values each)")
    w.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running dask.distributed scheduler, e.g. tcp://10.0.0.5:8786 "
                        "(default: a local cluster of this machine's cores)")
    w.add_argument("--workers", type=int,
                   help="local cluster: worker processes (default: one per core, at most one "
                        "per member)")
    w.add_argument("--threads", type=int,
                   help="numba threads per member (default: the cores shared among the "
                        "workers' task threads)")
    w.add_argument("--out", help="the sweep's folder (default results/sweep_<case>)")
    w.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="set a case key in every member (repeatable)")
    w.add_argument("--overwrite", action="store_true",
                   help="clear the folder first (without it, the same sweep again reuses its "
                        "completed members and resumes the others)")
    w.add_argument("--dry-run", action="store_true",
                   help="list the members and check every one's case; run and write nothing "
                        "(exit 0 all valid, 2 not)")
    w.set_defaults(func=cmd_sweep)
    c = sub.add_parser("check", help="validate a case and build its particles without "
                       "running it or writing anything (exit 0 valid, 2 not)")
    c.add_argument("case", help="path to a TOML case file, or a name from `sphframe cases`")
    for flag, kind, text in (("--tf", float, "end time [s]"), ("--dx", float, "spacing [m]"),
                             ("--dt", float, "fixed time step [s]"),
                             ("--threads", int, "numba threads")):
        c.add_argument(flag, type=kind, help=text)
    c.add_argument("--out", help="output folder (output.dir)")
    c.add_argument("--set", action="append", metavar="KEY=VALUE", help="set any case key")
    c.add_argument("--overwrite", action="store_true",
                   help="check as `sphframe run --overwrite` would: an earlier run in the "
                        "output folder is then no error")
    c.set_defaults(func=cmd_check)
    sub.add_parser("cases", help="list the bundled cases").set_defaults(func=cmd_cases)
    wu = sub.add_parser("warmup", help="compile the numba kernels of the bundled cases into "
                        "numba's cache, one process per core (what the first run would "
                        "otherwise do on one core)")
    wu.add_argument("--jobs", type=int, default=None,
                    help="processes (default: one per core)")
    wu.set_defaults(func=cmd_warmup)
    pp = sub.add_parser("plugins", help="list what each plugin registers; with NAME, one "
                        "item's description and parameters")
    pp.add_argument("name", nargs="?", help="a registered name (a step, law, boundary, writer, "
                                            "scheme or case)")
    pp.set_defaults(func=cmd_plugins)
    sc = sub.add_parser("schemes", help="list the schemes; with NAME, every step of one "
                        "scheme, in order, with every value it runs with")
    sc.add_argument("name", nargs="?", help="a registered scheme (default, paper, ...)")
    sc.set_defaults(func=cmd_schemes)
    pv = sub.add_parser("paraview", help="write RUN/paraview_scene.py, a ParaView script "
                        "that opens the run styled (fluid by pressure, walls grey, gauges "
                        "marked)")
    pv.add_argument("results", help="a results folder written by `sphframe run`")
    pv.set_defaults(func=cmd_paraview)
    p = sub.add_parser("plot", help="render results to PNG (snapshots, validation plots)")
    p.add_argument("what", choices=("snapshots", "front", "hydrostatic", "energy", "vmax",
                                    "gauges"),
                   help="snapshots: particles at given times; front: surge front vs "
                        "Martin & Moyce; hydrostatic: pressure vs depth; energy: E(t)/E0; "
                        "vmax: max |v| / sqrt(gH) against time (from run.log); gauges: "
                        "eta(t) per gauge against linear theory (from gauges.nc)")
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
    except PluginFailed as e:
        print(f"sphframe: error: {e}", file=sys.stderr)
        return 1
    except RunAborted as e:
        print(f"sphframe: {e}; frames written so far are kept, the last good state is "
              f"frames/particles_last_good.vtu", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"sphframe: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("sphframe: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
