"""Grid planner: compiled Dijkstra and A* against the pure-Python reference and skimage."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from companion.errors import VegError
from companion.mapping.planner import path_cost, shortest_path
from companion.mapping.reference import reference_dijkstra


def _random_grid(seed, shape=(60, 60), density=0.3):
    rng = np.random.default_rng(seed)
    g = rng.random(shape) < density
    g[0, 0] = g[-1, -1] = False
    return g


def _check_path(blocked, p, start, goal, corner_cut):
    cells = p.cells
    assert tuple(cells[0]) == start and tuple(cells[-1]) == goal
    steps = np.abs(np.diff(cells, axis=0))
    assert steps.max() <= 1 and (steps.sum(axis=1) > 0).all()  # 8-adjacent moves
    assert not blocked[cells[:, 0], cells[:, 1]].any()
    if not corner_cut:
        for (r, c), (nr, nc) in itertools.pairwise(cells):
            if r != nr and c != nc:
                assert not blocked[r, nc] and not blocked[nr, c]
    assert path_cost(cells) == pytest.approx(p.cost_cells)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("corner_cut", [False, True])
def test_dijkstra_and_astar_find_the_reference_cost(seed, corner_cut):
    g = _random_grid(seed)
    start, goal = (0, 0), (59, 59)
    ref = reference_dijkstra(g, start, goal, corner_cut=corner_cut)
    d = shortest_path(g, start, goal, "dijkstra", corner_cut=corner_cut)
    a = shortest_path(g, start, goal, "astar", corner_cut=corner_cut)
    if math.isinf(ref):
        assert d is None and a is None
        return
    assert d.cost_cells == pytest.approx(ref, abs=1e-9)
    assert a.cost_cells == pytest.approx(ref, abs=1e-9)
    assert a.expanded <= d.expanded  # the heuristic only prunes
    for p in (d, a):
        _check_path(g, p, start, goal, corner_cut)


def test_some_seeds_are_unreachable_and_all_agree():
    g = np.zeros((20, 20), dtype=bool)
    g[:, 10] = True  # a wall across the grid
    assert shortest_path(g, (0, 0), (19, 19)) is None
    assert math.isinf(reference_dijkstra(g, (0, 0), (19, 19)))
    g[5, 10] = False  # one gap: through it
    p = shortest_path(g, (0, 0), (19, 19))
    assert p is not None and [5, 10] in p.cells.tolist()


def test_same_cost_as_skimage_mcp_geometric_with_its_moves():
    from skimage.graph import MCP_Geometric

    g = _random_grid(11, (120, 90), 0.25)
    costs = np.where(g, np.inf, 1.0)
    cum, _ = MCP_Geometric(costs).find_costs([(0, 0)], [(119, 89)])
    p = shortest_path(g, (0, 0), (119, 89), "astar", corner_cut=True)
    assert p.cost_cells == pytest.approx(cum[119, 89], rel=1e-9)


def test_free_grid_costs_are_octile_distances():
    g = np.zeros((50, 80), dtype=bool)
    p = shortest_path(g, (3, 4), (40, 70), "astar")
    dr, dc = 37, 66
    assert p.cost_cells == pytest.approx(max(dr, dc) + (math.sqrt(2) - 1) * min(dr, dc))
    assert p.length_m(0.1) == pytest.approx(p.cost_cells * 0.1)


def test_bad_input_names_what_is_wrong():
    g = np.zeros((10, 10), dtype=bool)
    with pytest.raises(VegError, match="start cell"):
        shortest_path(g, (10, 0), (1, 1))
    with pytest.raises(VegError, match="goal cell"):
        shortest_path(g, (0, 0), (-1, 1))
    with pytest.raises(VegError, match="unknown method"):
        shortest_path(g, (0, 0), (1, 1), "bfs")
    with pytest.raises(VegError, match="2-D"):
        shortest_path(np.zeros(10, dtype=bool), (0, 0), (1, 1))
    g[0, 0] = True
    assert shortest_path(g, (0, 0), (5, 5)) is None  # starting inside an obstacle


def test_clearance_path_keeps_to_the_middle_and_squeezes_through_a_gap():
    from companion.mapping.grid import clearance
    from companion.mapping.planner import clearance_path

    cell = 0.1
    occ = np.zeros((40, 100), dtype=bool)  # a corridor 4 m wide (rows 0 and 39 are walls)
    occ[0, :] = occ[-1, :] = True
    occ[1:17, 50] = occ[23:39, 50] = True  # a wall across it with a 0.6 m gap at rows 17-22
    dist = clearance(occ, cell)
    start, goal = (8, 5), (8, 95)  # both near the north wall (0.7 m from it)
    wide = clearance_path(dist, start, goal, radius_m=0.25, prefer_m=1.0)
    short = shortest_path(dist <= 0.25 + 1e-9, start, goal)
    assert wide is not None and short is not None
    d_wide = dist[wide.cells[:, 0], wide.cells[:, 1]]
    d_short = dist[short.cells[:, 0], short.cells[:, 1]]
    assert d_wide.min() > 0.25  # never inside the hard radius: it goes through the gap
    assert np.median(d_wide) >= 1.0 - 1e-9 > np.median(d_short)  # and keeps off the walls
    assert wide.cost_cells < 1.5 * short.cost_cells  # at a bounded detour
    assert clearance_path(dist, start, goal, radius_m=0.35, prefer_m=1.0) is None  # gap shut
    with pytest.raises(VegError, match="goal"):
        clearance_path(dist, start, (8, 200), radius_m=0.25, prefer_m=1.0)
