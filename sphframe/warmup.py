"""Compiling the kernels on every core: a manifest of signatures, compiled in parallel.

numba compiles a kernel the first time it is called, one after the other in the calling
process, so a first run on a fresh install spends about a minute on one core before its first
step (``docs/performance.md``, "Cold start"). Compiling does not need the call, only the
argument types: ``compile_manifest.json`` (next to this module) lists the kernels that the
bundled cases call from Python, each with its argument types and the seconds it took, in the
order a run calls them. With it,

* ``sphframe warmup`` compiles the whole list into numba's cache in one process per core,
  the kernels dealt out by their compile time;
* a run that finds its cache cold (its first compile starts) starts one *helper* process that
  compiles the list from its end, while the run compiles from its start: each loads from the
  cache what the other has finished (numba checks the cache before it compiles), so on two
  cores the two meet about half-way. ``SPHFRAME_COMPILE_HELPER=0`` turns the helper off.

A manifest that has fallen behind the code costs time, never correctness: an entry whose
kernel has gone or whose types no longer match is skipped or compiles a signature that is not
used, and the run compiles what it needs itself. ``python -m sphframe.warmup --record``
rewrites the manifest from an empty cache (a minute or two).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

MANIFEST = Path(__file__).with_name("compile_manifest.json")
#: set in the processes this module starts, so that they never start helpers of their own
_CHILD_ENV = "SPHFRAME_COMPILE_HELPER"


# ---------------------------------------------------------------------------- types <-> JSON
class Unsupported(TypeError):
    """An argument type the manifest cannot write down (the kernel is left out of it)."""


def encode(t):
    """A numba type as JSON: arrays, scalars and (named) tuples of them."""
    from numba.core import types

    if isinstance(t, types.Array):
        return {"array": [str(t.dtype), t.ndim, t.layout, bool(t.mutable)]}
    if isinstance(t, (types.Integer, types.Float, types.Boolean)) and not isinstance(
            t, types.Literal):
        return str(t)
    if isinstance(t, types.BaseNamedTuple):
        cls = t.instance_class
        return {"namedtuple": f"{cls.__module__}:{cls.__qualname__}",
                "items": [encode(x) for x in t.types]}
    if isinstance(t, types.BaseTuple) and type(t) in (types.Tuple, types.UniTuple):
        return {"tuple": [encode(x) for x in t.types]}
    raise Unsupported(str(t))


def decode(obj):
    """The numba type that :func:`encode` wrote."""
    import numpy as np
    from numba import from_dtype
    from numba.core import types

    if isinstance(obj, str):
        return getattr(types, obj)
    if "array" in obj:
        dtype, ndim, layout, mutable = obj["array"]
        return types.Array(from_dtype(np.dtype(dtype)), ndim, layout, readonly=not mutable)
    if "namedtuple" in obj:
        module, name = obj["namedtuple"].split(":")
        cls = getattr(importlib.import_module(module), name)
        return types.BaseTuple.from_types([decode(x) for x in obj["items"]], cls)
    if "tuple" in obj:
        return types.BaseTuple.from_types([decode(x) for x in obj["tuple"]])
    raise Unsupported(str(obj))


def load() -> list[dict]:
    """The manifest's entries ({"kernel": "module:name", "args": [...], "seconds": s}), or
    none where it is missing or unreadable."""
    try:
        return json.loads(MANIFEST.read_text())["kernels"]
    except (OSError, ValueError, KeyError):
        return []


def compile_entries(entries) -> tuple[int, int]:
    """Compile each entry's kernel for its types into numba's cache (a kernel already in the
    cache is loaded, not compiled). Returns (compiled or loaded, skipped)."""
    done = skipped = 0
    for entry in entries:
        try:
            module, name = entry["kernel"].split(":")
            kernel = getattr(importlib.import_module(module), name)
            kernel.compile(tuple(decode(a) for a in entry["args"]))
            done += 1
        except Exception:  # noqa: BLE001 - a stale entry is skipped, the run compiles its own
            skipped += 1
    return done, skipped


def shares(entries, n: int) -> list[list[dict]]:
    """The entries dealt out to ``n`` processes, the longest compiles first, each to the
    process with the least work so far (each share keeps the manifest's order)."""
    load_s = [0.0] * n
    owner = {}
    for i in sorted(range(len(entries)), key=lambda i: -entries[i].get("seconds", 1.0)):
        k = min(range(n), key=load_s.__getitem__)
        owner[i] = k
        load_s[k] += entries[i].get("seconds", 1.0)
    return [[e for i, e in enumerate(entries) if owner[i] == k] for k in range(n)]


def helper_order(entries) -> list[dict]:
    """What the helper compiles: the first recorded case's kernels (the default scheme's, which
    most runs call) from the last to the first, then the other cases' in their order."""
    first = entries[0].get("case") if entries else None
    own = [e for e in entries if e.get("case") == first]
    return own[::-1] + [e for e in entries if e.get("case") != first]


# ---------------------------------------------------------------------------- processes
def _child(args: list[str]) -> subprocess.Popen:
    env = dict(os.environ, **{_CHILD_ENV: "0"})
    return subprocess.Popen([sys.executable, "-m", "sphframe.warmup", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def warmup(jobs: int | None = None, say=print) -> int:
    """Compile the manifest into numba's cache in ``jobs`` processes (default: one per core).
    Returns the number of kernels compiled or loaded."""
    entries = load()
    if not entries:
        say("sphframe warmup: no compile manifest; the first run compiles as it goes")
        return 0
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(entries)))
    t0 = time.perf_counter()
    say(f"sphframe warmup: compiling {len(entries)} kernels in {jobs} process"
        f"{'es' if jobs > 1 else ''} (numba caches them; once per installation) ...")
    procs = [_child(["--share", f"{k}/{jobs}"]) for k in range(jobs)]
    failed = sum(p.wait() != 0 for p in procs)
    say(f"sphframe warmup: done in {time.perf_counter() - t0:.1f} s"
        + (f" ({failed} process{'es' if failed > 1 else ''} failed)" if failed else ""))
    return len(entries)


class _Helper:
    """Starts the helper process at the first compile of a run's kernels (once a process)."""

    def __init__(self):
        self.proc = None
        self.started = False
        self.lock = threading.Lock()

    def on_compile(self, event) -> None:
        if self.started:
            return
        with self.lock:
            if self.started:
                return
            self.started = True
            try:
                if load() and (os.cpu_count() or 1) > 1:
                    self.proc = _child(["--reverse"])
            except Exception:  # noqa: BLE001 - a helper is an optimisation, never an error
                self.proc = None

    def stop(self) -> None:
        p = self.proc
        if p is not None and p.poll() is None:
            p.terminate()   # numba writes its cache files whole (a new file, then a rename)
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()


_HELPER = _Helper()


def assist() -> None:
    """From now on, the first numba compile in this process starts the helper process (see
    the module docstring); it is stopped when the process exits. Does nothing in the helper
    itself, with ``SPHFRAME_COMPILE_HELPER=0``, or a second time."""
    if os.environ.get(_CHILD_ENV, "1") == "0" or getattr(assist, "_on", False):
        return
    assist._on = True
    import atexit

    from numba.core import event

    class _Listener(event.Listener):
        def on_start(self, e):
            _HELPER.on_compile(e)

        def on_end(self, e):
            pass

    event.register("numba:compile", _Listener())
    atexit.register(_HELPER.stop)


# ---------------------------------------------------------------------------- recording
_RECORD_CASES = [("dam_break", {"dx": 0.05}), ("regular_waves", {"dx": 0.04}),
                 ("still_tank", {"dx": 0.05}), ("bingham_slump", {}), ("poiseuille", {})]


def _record_here() -> list[dict]:
    """Run each recording case for two steps and list the kernels called from Python."""
    from numba.core import event

    import sphframe

    entries, seen, stack, current = [], set(), [], [""]

    class _Rec(event.Listener):
        def on_start(self, e):
            stack.append(time.perf_counter())

        def on_end(self, e):
            t0 = stack.pop()
            if stack:
                return  # a callee, compiled with its caller
            f = e.data["dispatcher"].py_func
            name = f"{f.__module__}:{f.__qualname__}"
            if f.__module__.startswith("numba") or "<locals>" in name:
                return
            try:
                args = [encode(a) for a in e.data["args"]]
            except Unsupported:
                return
            key = (name, json.dumps(args))
            if key not in seen:
                seen.add(key)
                entries.append({"kernel": name, "args": args, "case": current[0],
                                "seconds": round(time.perf_counter() - t0, 2)})

    event.register("numba:compile", _Rec())
    with tempfile.TemporaryDirectory() as tmp:
        for case, over in _RECORD_CASES:
            current[0] = case
            sphframe.run(case, out=os.path.join(tmp, case), output__progress=False,
                         run__max_steps=2, **over)
    return entries


def record() -> int:
    """Rewrite the manifest from an empty cache (in a child process with its own
    ``NUMBA_CACHE_DIR``). Returns the number of entries."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, **{_CHILD_ENV: "0"})
        out = subprocess.run([sys.executable, "-m", "sphframe.warmup", "--record-here"],
                             env=env, check=True, capture_output=True, text=True)
    entries = json.loads(out.stdout.strip().splitlines()[-1])
    text = json.dumps({"about": "kernels the bundled cases call, in call order; written by "
                                "python -m sphframe.warmup --record",
                       "kernels": entries}, indent=1)
    tmp = MANIFEST.with_suffix(".json.tmp")
    tmp.write_text(text + "\n")
    os.replace(tmp, MANIFEST)
    return len(entries)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sphframe.warmup", description=__doc__.split(
        "\n")[0])
    ap.add_argument("--share", help="K/N: compile share K of N (a warmup process)")
    ap.add_argument("--reverse", action="store_true", help="compile all, last first (helper)")
    ap.add_argument("--record", action="store_true", help="rewrite the manifest")
    ap.add_argument("--record-here", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--jobs", type=int, default=None)
    a = ap.parse_args(argv)
    if a.record_here:
        print(json.dumps(_record_here()))
        return 0
    if a.record:
        print(f"compile manifest: {record()} kernels -> {MANIFEST}")
        return 0
    entries = load()
    if a.share:
        k, n = (int(v) for v in a.share.split("/"))
        compile_entries(shares(entries, n)[k])
        return 0
    if a.reverse:
        compile_entries(helper_order(entries))
        return 0
    warmup(a.jobs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
