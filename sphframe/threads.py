"""How many threads the compiled loops use, and how idle threads wait.

With one other busy process on a 2-core machine, 1 000 steps of the paper's dam break took
11.7 s on 2 threads against 3.0 s on one: every parallel loop waits at its end for the thread
that shares a core with the other process (docs/performance.md,
``python bench/bench_default.py shared``). So ``run.threads = 0`` (the default) counts the cores
that are idle when the run starts (from ``/proc/stat`` over 0.1 s) and uses that many, at least
one. On an idle machine that is every core.

Making idle OpenMP threads sleep (``OMP_WAIT_POLICY=PASSIVE``) also helps under load (3.6 s on
2 threads) but halves the throughput of an idle machine (1.0-1.6 M against 2.2-2.4 M
particle-steps/s at dx = 0.01 m), so it is left to the user: set it in the environment where
the load starts after the run does.
"""

from __future__ import annotations

import os
import time


def _cpu_idle_and_total():
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return v[3] + (v[4] if len(v) > 4 else 0), sum(v[:8])


def idle_cores(usable: int, sample_s: float = 0.1) -> int:
    """How many of ``usable`` cores are idle now, from ``/proc/stat`` over ``sample_s``."""
    a = _cpu_idle_and_total()
    time.sleep(sample_s)
    b = _cpu_idle_and_total()
    if a is None or b is None or b[1] <= a[1]:
        return usable
    total_cores = os.cpu_count() or usable
    idle = total_cores * (b[0] - a[0]) / (b[1] - a[1])
    return max(1, min(usable, int(idle + 0.3)))


def usable_cores() -> int:
    """The cores this process may run numba threads on: its CPU affinity, capped by
    ``NUMBA_NUM_THREADS`` (the most ``run.threads`` may be)."""
    import numba
    return min(len(os.sched_getaffinity(0)), numba.config.NUMBA_NUM_THREADS)


def threads_for(requested: int) -> int:
    """The thread count for ``run.threads``: as asked, or (0) the idle cores this process may
    use."""
    if requested:
        return requested
    return idle_cores(usable_cores())
