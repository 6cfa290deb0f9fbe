"""Shortest paths on the inflated occupancy grid: Dijkstra and A* (compiled, native/gridpath.c).

8-connected, uniform cost per metre (a diagonal step costs sqrt(2) cells); A* uses the octile
heuristic, which is admissible, so both return the same cost (tests check it against a
pure-Python reference). Cells are (row, col) = (north index, east index) of the grid.

:func:`clearance_path` is the navigator's option for flight: the same 8-connected search with
a cost per metre that grows as a cell comes closer to obstacles than a preferred clearance
(the inflation cost of ROS navigation's costmaps), so routes keep to corridor centres where
the corridors allow and still squeeze through narrower places; it runs on
skimage.graph.MCP_Geometric.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np
from skimage.graph import MCP_Geometric

from companion.errors import VegError
from companion.mapping.native import HeapEntry, library

METHODS = ("dijkstra", "astar")
#: extra cost per metre at the hard radius, falling quadratically to 0 at the preferred
#: clearance: a route accepts a detour of up to that factor to stay clear of a wall
CLEARANCE_WEIGHT = 3.0


@dataclass
class GridPath:
    """A path found on the grid."""

    cells: np.ndarray  # (k, 2) int rows/cols from start to goal
    cost_cells: float  # length in cell units (straight 1, diagonal sqrt(2))
    expanded: int  # cells the search closed
    method: str

    def length_m(self, cell_m: float) -> float:
        """Path length in metres for a grid of ``cell_m`` cells."""
        return self.cost_cells * cell_m


def _index(cell: tuple[int, int], shape: tuple[int, int], what: str) -> int:
    r, c = int(cell[0]), int(cell[1])
    if not (0 <= r < shape[0] and 0 <= c < shape[1]):
        raise VegError(f"planner: {what} cell {cell} is outside the {shape[0]}x{shape[1]} grid")
    return r * shape[1] + c


def shortest_path(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
                  method: str = "astar", corner_cut: bool = False) -> GridPath | None:
    """Optimal 8-connected path from ``start`` to ``goal`` avoiding ``blocked`` cells.

    Parameters
    ----------
    blocked
        2-D bool array, True where the vehicle may not be (obstacles after inflation).
    start, goal
        (row, col) cells.
    method
        ``"astar"`` (octile heuristic) or ``"dijkstra"``; the cost is the same.
    corner_cut
        Allow a diagonal step past a blocked cell's corner (as skimage's MCP_Geometric).

    Returns
    -------
    GridPath or None
        None when the goal cannot be reached (or start/goal are blocked).
    """
    if method not in METHODS:
        raise VegError(f"planner: unknown method {method!r} (one of {', '.join(METHODS)})")
    grid = np.ascontiguousarray(blocked, dtype=np.uint8)
    if grid.ndim != 2:
        raise VegError(f"planner: the grid must be 2-D, got shape {blocked.shape}")
    rows, cols = grid.shape
    s, g = _index(start, grid.shape, "start"), _index(goal, grid.shape, "goal")
    n = rows * cols
    dist = np.empty(n, dtype=np.float64)
    parent = np.empty(n, dtype=np.int32)
    closed = np.empty(n, dtype=np.uint8)
    expanded = ctypes.c_int64(0)
    cap = 2 * n + 16
    while True:  # the lazy heap rarely needs more than 2n entries; grow and redo if it does
        heap = (HeapEntry * cap)()
        cost = library().gridpath_search(
            grid.ctypes.data, rows, cols, s, g, int(method == "astar"), int(not corner_cut),
            dist.ctypes.data, parent.ctypes.data, closed.ctypes.data, ctypes.addressof(heap),
            cap, ctypes.byref(expanded))
        if cost != -1.0:
            break
        cap *= 2
    if not np.isfinite(cost):
        return None
    chain = [g]
    while chain[-1] != s:
        chain.append(int(parent[chain[-1]]))
    idx = np.array(chain[::-1], dtype=np.int64)
    cells = np.stack([idx // cols, idx % cols], axis=1)
    return GridPath(cells, float(cost), int(expanded.value), method)


def path_cost(cells: np.ndarray) -> float:
    """Length of a cell path in cell units (to compare paths from different planners)."""
    d = np.abs(np.diff(np.asarray(cells), axis=0))
    diag = np.minimum(d[:, 0], d[:, 1])
    straight = np.maximum(d[:, 0], d[:, 1]) - diag
    return float(np.sum(straight) + np.sqrt(2.0) * np.sum(diag))


def clearance_path(clearance_m: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
                   radius_m: float, prefer_m: float, weight: float = CLEARANCE_WEIGHT,
                   prefer_clearance_m: np.ndarray | None = None) -> GridPath | None:
    """Cheapest 8-connected path that never comes within ``radius_m`` of an obstacle and
    pays for each metre flown closer than ``prefer_m``. Its diagonal moves may pass a
    blocked cell's corner (MCP_Geometric's move set, ``corner_cut=True`` of
    :func:`shortest_path`): on an inflated grid that comes at most half a cell diagonal
    (0.07 m at 0.1 m cells) closer than ``radius_m``.

    Parameters
    ----------
    clearance_m
        2-D distance from each cell to the nearest obstacle [m] (OccupancyGrid.clearance_m).
    start, goal
        (row, col) cells.
    radius_m, prefer_m
        Hard clearance (cells at or within it are blocked) and preferred clearance [m].
    weight
        Cost per metre added at ``radius_m``: cost = 1 + weight ((prefer - d) / (prefer -
        radius))^2 for radius < d < prefer, 1 beyond.
    prefer_clearance_m
        The distances the cost is paid on, when they differ from the hard ones (the same
        shape; e.g. to places that may be obstacles: Navigator ``unseen_wall_m``); at or
        within ``radius_m`` of those the cost is 1 + weight, not blocked.

    Returns
    -------
    GridPath or None
        None when the goal cannot be reached (or start/goal are blocked).
    """
    d = np.asarray(clearance_m, dtype=float)
    if d.ndim != 2:
        raise VegError(f"planner: the clearance map must be 2-D, got shape {d.shape}")
    s, g = tuple(map(int, start)), tuple(map(int, goal))
    _index(s, d.shape, "start")  # out-of-grid cells: a VegError naming which
    _index(g, d.shape, "goal")
    soft = d if prefer_clearance_m is None else np.asarray(prefer_clearance_m, dtype=float)
    if soft.shape != d.shape:
        raise VegError(f"planner: the preferred-clearance map has shape {soft.shape}, the "
                       f"clearance map {d.shape}")
    band = max(prefer_m - radius_m, 1e-9)
    cost = 1.0 + weight * np.clip((prefer_m - soft) / band, 0.0, 1.0) ** 2
    cost[d <= radius_m + 1e-9] = np.inf
    if not (np.isfinite(cost[s]) and np.isfinite(cost[g])):
        return None
    mcp = MCP_Geometric(cost, fully_connected=True)
    cum, _ = mcp.find_costs([s], [g])
    if not np.isfinite(cum[g]):
        return None
    cells = np.asarray(mcp.traceback(g), dtype=np.int64)
    return GridPath(cells, path_cost(cells), int(np.isfinite(cum).sum()), "clearance")
