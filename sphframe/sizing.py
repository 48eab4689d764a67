"""How much memory a case may take, decided before any particle is made."""

from __future__ import annotations

import os

#: Rough memory per particle used to refuse oversize cases: fields and scratch (~0.6 kB), the
#: Verlet table (48 x 4 B) and the pair table (48 x (4 + 8 dim + 16) B); measured 2.4 kB in 2-D.
BYTES_PER_PARTICLE = 4000


def memory_limit_bytes(case) -> float:
    """The memory a case may use: ``run.memory_limit_gib``, or 80 % of the machine's RAM."""
    limit = case["run"]["memory_limit_gib"] * 2 ** 30
    if not limit:
        limit = 0.8 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    return limit
