"""A checkpoint's size and write time, and the time to read and restore it. Never a test.

    python bench/checkpoint_size.py [--dx 0.01 0.005] [--repeat 5]

For each spacing: the dam break (default scheme) is set up and run for 30 steps, so that every
field and plugin state is filled; then its checkpoint is written ``--repeat`` times into a
temporary folder (each write is the whole state, fsync'ed) and read back and restored as
``sphframe run --resume`` does. Prints one line per spacing and writes
bench/results/checkpoint_size.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import sphframe
from sphframe import checkpoint
from sphframe.api import make_output_dir
from sphframe.recorder import Recorder

ROOT = Path(__file__).resolve().parents[1]


def measure(dx: float, repeat: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        sim = sphframe.prepare("dam_break", {"dx": dx, "out": f"{tmp}/run", "run.max_steps": 30,
                                             "output.writers": [], "output.progress": False})
        make_output_dir(sim)
        sim.run()
        rec = Recorder(sim)      # a recorder for the state_dict; the run itself is done
        rec.t_loop = time.perf_counter()
        writes, size = [], 0
        for k in range(repeat):
            path = Path(tmp) / f"c{k}.npz"
            t0 = time.perf_counter()
            size = sim.save_checkpoint(path, rec)
            writes.append(time.perf_counter() - t0)
        reads = []
        for k in range(repeat):
            t0 = time.perf_counter()
            arrays, meta = checkpoint.read(Path(tmp) / f"c{k}.npz")
            sim.restore(arrays, meta)
            reads.append(time.perf_counter() - t0)
        rec.log.close()
        return {"dx_m": dx, "particles": sim.particles.n, "fields": len(sim.particles.fields),
                "bytes": size, "bytes_per_particle": size / sim.particles.n,
                "write_s_median": statistics.median(writes), "write_s_max": max(writes),
                "read_restore_s_median": statistics.median(reads)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.01, 0.005])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rows = [measure(dx, args.repeat) for dx in args.dx]
    for r in rows:
        print(f"dx = {r['dx_m']:g} m: {r['particles']:,} particles, {r['fields']} fields, "
              f"checkpoint {r['bytes'] / 2**20:.1f} MiB ({r['bytes_per_particle']:.0f} B/particle), "
              f"write {r['write_s_median'] * 1e3:.0f} ms (max {r['write_s_max'] * 1e3:.0f}), "
              f"read + restore {r['read_restore_s_median'] * 1e3:.0f} ms")
    out = ROOT / "bench" / "results" / "checkpoint_size.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
