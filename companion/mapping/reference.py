"""Pure-Python Dijkstra with a heap: the reference the compiled planner is checked against.

Deliberately plain (one loop, heapq); far too slow for the vehicle, right by construction.
"""

from __future__ import annotations

import heapq
import math

import numpy as np


def reference_dijkstra(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
                       corner_cut: bool = False) -> float:
    """Optimal 8-connected cost in cells from ``start`` to ``goal`` (inf when unreachable)."""
    rows, cols = blocked.shape
    if blocked[start] or blocked[goal]:
        return math.inf
    dist = {start: 0.0}
    heap = [(0.0, start)]
    done = set()
    steps = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0), (-1, -1, math.sqrt(2)),
             (-1, 1, math.sqrt(2)), (1, -1, math.sqrt(2)), (1, 1, math.sqrt(2))]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) in done:
            continue
        done.add((r, c))
        if (r, c) == goal:
            return d
        for dr, dc, w in steps:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols) or blocked[nr, nc]:
                continue
            if dr and dc and not corner_cut and (blocked[r, nc] or blocked[nr, c]):
                continue
            nd = d + w
            if nd < dist.get((nr, nc), math.inf):
                dist[(nr, nc)] = nd
                heapq.heappush(heap, (nd, (nr, nc)))
    return math.inf
