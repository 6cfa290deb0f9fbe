"""Occupancy grid from map points: a SITL maze mapped from ground-truth landmarks, noise
cleared by later rays, walls kept, inflation, and a plan through the mapped maze."""

from __future__ import annotations

import numpy as np
import pytest

from companion.errors import VegError
from companion.mapping.grid import GridSpec, OccupancyGrid, inflate
from companion.mapping.planner import shortest_path
from sitl.mappoints import visible_wall_points
from sitl.worlds import maze

CELL = 0.1


def _mapped_maze(seed=3):
    world = maze(seed, cells=(5, 5))
    spec = GridSpec(origin_ne=(-0.5, -0.5), size_m=(world.size_m[0] + 1, world.size_m[1] + 1))
    grid = OccupancyGrid(spec)
    truth = world.obstacles(CELL)  # walls and objects: what the landmarks lie on
    # walk the true shortest path through the maze, looking around at every cell centre
    blocked_truth = inflate(truth, 0.2, CELL)
    start = tuple(int(v / CELL) for v in world.start[:2])
    goal = tuple(int(v / CELL) for v in world.goal)
    walk = shortest_path(blocked_truth, start, goal)
    rng = np.random.default_rng(seed)
    for r, c in walk.cells[::5]:
        cam = ((r + 0.5) * CELL, (c + 0.5) * CELL)
        for yaw in (0.0, np.pi / 2, np.pi, -np.pi / 2):
            grid.update(visible_wall_points(world, cam, yaw, rng), (*cam, -1.0))
    return world, grid, truth, walk


def _truth_in_grid(grid, truth):
    """Ground truth resampled onto the grid's cells (the grid starts at -0.5 m)."""
    out = np.zeros(grid.logodds.shape, dtype=bool)
    off = round(0.5 / CELL)
    out[off:off + truth.shape[0], off:off + truth.shape[1]] = truth
    return out


def test_mapped_walls_match_the_ground_truth_near_the_flight_path():
    _world, grid, truth, _walk = _mapped_maze()
    occ = grid.occupied()
    t = _truth_in_grid(grid, truth)
    near_t = inflate(t, 0.15, CELL)  # wall cells within noise of a true wall
    precision = (occ & near_t).sum() / max(occ.sum(), 1)
    assert precision > 0.95  # what it calls a wall is a wall
    seen = grid.known()
    recall = (inflate(occ, 0.15, CELL) & t & seen).sum() / max((t & seen).sum(), 1)
    assert recall > 0.8  # and the walls it saw are in the map
    assert (~grid.known()).sum() > 0  # unexplored space stays unknown, not free


def test_plan_through_the_mapped_maze_is_collision_free_in_truth():
    _world, grid, truth, walk = _mapped_maze()
    blocked = grid.blocked(radius_m=0.25)
    off = round(0.5 / CELL)
    start = (walk.cells[0][0] + off, walk.cells[0][1] + off)
    goal = (walk.cells[-1][0] + off, walk.cells[-1][1] + off)
    p = shortest_path(blocked, start, goal)
    assert p is not None
    t = inflate(_truth_in_grid(grid, truth), 0.2, CELL)  # 0.2 m: the airframe's radius
    assert not t[p.cells[:, 0], p.cells[:, 1]].any()
    assert p.length_m(CELL) < 1.3 * walk.length_m(CELL)


def test_a_spurious_point_is_cleared_by_later_rays_and_a_wall_seen_once_is_kept():
    grid = OccupancyGrid(GridSpec(size_m=(6.0, 6.0)))
    cam = (0.5, 3.0, -1.0)
    grid.update(np.array([[3.0, 3.0, -1.0]]), cam)  # noise in the corridor
    r, c = grid.cell(3.0, 3.0)
    assert grid.occupied()[r, c]
    for _ in range(3):  # a wall further on, seen through that cell
        grid.update(np.array([[5.5, 3.0, -1.0]]), cam)
    assert not grid.occupied()[r, c]
    wr, wc = grid.cell(5.5, 3.0)
    assert grid.occupied()[wr, wc]
    for _ in range(20):  # looking elsewhere: no evidence about the wall, no decay
        grid.update(np.array([[0.5, 5.5, -1.0]]), cam)
    assert grid.occupied()[wr, wc]


def test_free_rays_carve_unseen_space_but_never_clear_a_hit():
    grid = OccupancyGrid(GridSpec(size_m=(6.0, 6.0)))
    cam = (0.5, 3.0, -1.0)
    grid.update(np.array([[3.0, 3.0, -1.0]]), cam)  # a wall seen once, on the ray below
    r, c = grid.cell(3.0, 3.0)
    before = grid.logodds[r, c]
    for _ in range(5):  # a point of uncertain depth beyond it: its ray, cut short, is free
        grid.update(np.zeros((0, 3)), cam, free_ends_ned=np.array([[5.0, 3.0, -1.0]]))
    assert grid.logodds[r, c] == before and grid.occupied()[r, c]
    fr, fc = grid.cell(2.0, 3.0)
    er, ec = grid.cell(5.0, 3.0)
    assert grid.known()[fr, fc] and not grid.occupied()[fr, fc]  # unseen before: now free
    assert not grid.occupied()[er, ec] and not grid.known()[er, ec]  # no hit at the end
    grid.update(np.zeros((0, 3)), cam, free_ends_ned=np.array([[np.nan, 3.0, -1.0]]))


def test_floor_and_ceiling_points_are_not_walls_and_bad_points_are_skipped():
    grid = OccupancyGrid(GridSpec(size_m=(4.0, 4.0)))
    used = grid.update(np.array([[2.0, 2.0, 0.0], [2.0, 1.0, -3.5], [np.nan, 1.0, -1.0],
                                 [9.0, 9.0, -1.0]]), (0.5, 0.5, -1.0))
    assert used == 0 and not grid.occupied().any() and grid.outside == 1
    assert grid.known().any()  # the rays carved free space


def test_inflation_radius_and_errors():
    occ = np.zeros((21, 21), dtype=bool)
    occ[10, 10] = True
    b = inflate(occ, 0.3, CELL)
    assert b[10, 13] and not b[10, 14] and b[12, 12] and not b[13, 13]
    with pytest.raises(VegError, match="cell size"):
        OccupancyGrid(GridSpec(cell_m=0.0))


def test_the_vehicles_own_footprint_is_free_space():
    grid = OccupancyGrid(GridSpec(size_m=(4.0, 4.0)))
    grid.mark_free(2.0, 2.0, 0.2)
    r, c = grid.cell(2.0, 2.0)
    assert grid.known()[r, c] and not grid.occupied()[r, c]
    assert not grid.known()[grid.cell(2.0, 2.5)]  # only the disc
