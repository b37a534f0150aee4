"""Check order along an edge: ends first, then midpoints (collisions are found early on average)."""

from __future__ import annotations

import functools

import numpy as np


@functools.lru_cache(maxsize=4096)
def bisection_order(n: int) -> np.ndarray:
    """Indices 0..n-1, ends first, then midpoints recursively (read-only, cached per ``n``)."""
    if n <= 2:
        order = list(range(n))
    else:
        order = [0, n - 1]
        seen = {0, n - 1}
        segs = [(0, n - 1)]
        while segs:
            nxt = []
            for lo, hi in segs:
                if hi - lo > 1:
                    m = (lo + hi) // 2
                    if m not in seen:
                        order.append(m)
                        seen.add(m)
                    nxt += [(lo, m), (m, hi)]
            segs = nxt
    arr = np.asarray(order, dtype=np.int64)
    arr.setflags(write=False)
    return arr
