"""Shortcutting, timing limits, and the navigator's replanning on a growing map."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from companion.mapping.grid import L_HIT, L_MAX, GridSpec, OccupancyGrid
from companion.mapping.navigator import GAZE_MAX_OFF_RAD, Navigator
from companion.mapping.planner import shortest_path
from companion.mapping.trajectory import line_of_sight, shortcut, supercover, time_path


def test_supercover_touches_every_crossed_cell():
    cells = supercover(0, 0, 3, 3)
    assert cells[0] == (0, 0) and cells[-1] == (3, 3)
    assert (0, 1) in cells and (1, 0) in cells  # the corners a diagonal grazes
    cells = supercover(5, 2, 1, 9)
    assert cells[0] == (5, 2) and cells[-1] == (1, 9)
    for (r, c), (nr, nc) in itertools.pairwise(cells):
        assert max(abs(r - nr), abs(c - nc)) <= 1


def test_shortcut_keeps_the_path_clear_and_pulls_the_string():
    free = np.zeros((40, 40), dtype=bool)
    p = shortest_path(free, (2, 2), (37, 30))
    assert len(shortcut(p.cells, free)) == 2  # open space: one straight segment
    walled = free.copy()
    walled[10:40, 20] = True  # a wall the path must go around
    p = shortest_path(walled, (35, 5), (35, 35))
    verts = shortcut(p.cells, walled)
    assert len(verts) >= 3
    for a, b in itertools.pairwise(verts):
        assert line_of_sight(walled, tuple(a), tuple(b))
    assert line_of_sight(walled, (35, 5), (35, 35)) is False


def _sampled(traj, dt=0.01):
    ts = np.arange(0, traj.duration_s + dt, dt)
    pos = np.array([traj.sample(t)[0] for t in ts])
    vel = np.array([traj.sample(t)[1] for t in ts])
    return ts, pos, vel


@pytest.mark.parametrize("pts", [
    [(0, 0), (5, 0)],
    [(0, 0), (3, 0), (3, 3), (6, 3)],
    [(0, 0), (2, 0), (0.2, 0.1)],  # nearly a U-turn
    [(0, 0), (0.3, 0.0)],  # too short to reach full speed
])
def test_timed_path_respects_speed_and_acceleration_limits(pts):
    v_max, a_max = 0.8, 0.6
    traj = time_path(np.array(pts, dtype=float), v_max, a_max)
    ts, pos, vel = _sampled(traj)
    speed = np.linalg.norm(vel, axis=1)
    assert speed.max() <= v_max + 1e-9
    assert np.allclose(pos[0], pts[0]) and np.allclose(pos[-1], pts[-1])
    assert speed[0] == 0.0 and speed[-1] == 0.0
    accel = np.abs(np.diff(speed)) / np.diff(ts)
    assert accel.max() <= a_max * 1.05 + 1e-6
    step = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    assert step.max() <= v_max * 0.01 + 1e-6  # continuous: no jumps
    assert traj.duration_s >= traj.length_m / v_max


def test_u_turn_corner_is_taken_at_rest():
    traj = time_path(np.array([(0, 0), (2, 0), (0, 0)], dtype=float), 1.0, 1.0)
    assert traj.v[1] == pytest.approx(0.0, abs=1e-9)


def _wall_points(n0, e0, n1, e1, k=40):
    f = np.linspace(0, 1, k)
    return np.stack([n0 + f * (n1 - n0), e0 + f * (e1 - e0), np.full(k, -1.0)], axis=1)


def _follow(nav, t0, seconds, dt=0.05, on_step=None):
    t, trace = t0, []
    while t < t0 + seconds:
        sp = nav.setpoint(t)
        if sp is None:
            break
        trace.append(sp[0])
        if on_step:
            on_step(t)
        if nav.done(t):
            break
        t += dt
    return np.array(trace), t


def test_navigator_replans_around_a_wall_that_appears_and_ends_at_the_goal():
    grid = OccupancyGrid(GridSpec(size_m=(8.0, 8.0)))
    nav = Navigator(grid, v_max_m_s=1.0, a_max_m_s2=1.0, require_seen=False)
    assert nav.plan(0.0, (1.0, 4.0, -1.0), (7.0, 4.0, -1.5))  # nothing known: straight
    assert len(nav.leg.traj.points) == 2
    seen = {"done": False}

    def maybe_see_wall(t):
        if t >= 1.5 and not seen["done"]:  # a wall across the way, seen on the way
            nav.update_map(_wall_points(4.0, 1.5, 4.0, 6.5), (3.0, 4.0, -1.0))
            seen["done"] = True

    trace, t_end = _follow(nav, 0.0, 40.0, on_step=maybe_see_wall)
    assert nav.switches >= 1 and nav.done(t_end)
    assert math.dist(trace[-1][:2], (7.0, 4.0)) < 1e-6 and trace[-1][2] == pytest.approx(-1.5)
    blocked = grid.blocked(0.2)  # the airframe's radius: never inside a wall
    for n, e, _ in trace:
        r, c = grid.cell(n, e)
        assert not blocked[r, c]
    assert np.linalg.norm(np.diff(trace, axis=0), axis=1).max() < 0.1  # no setpoint jump


def test_navigator_keeps_its_trajectory_when_the_map_does_not_matter():
    grid = OccupancyGrid(GridSpec(size_m=(8.0, 8.0)))
    nav = Navigator(grid, require_seen=False)
    assert nav.plan(0.0, (1.0, 1.0, -1.0), (6.0, 1.0, -1.0))
    nav.update_map(_wall_points(2.0, 6.0, 6.0, 6.0), (1.0, 4.0, -1.0))  # far to the side
    _follow(nav, 0.0, 3.0)
    assert nav.replans >= 2 and nav.switches == 0


def test_unreachable_and_blocked_goals_give_reasons():
    grid = OccupancyGrid(GridSpec(size_m=(6.0, 6.0)))
    nav = Navigator(grid)
    nav.update_map(_wall_points(3.0, 0.0, 3.0, 6.0, 120), (1.0, 3.0, -1.0))
    assert not nav.plan(0.0, (1.0, 3.0, -1.0), (5.0, 3.0, -1.0))
    assert "no path" in nav.reason
    assert "of an obstacle" in nav.reachable((1.0, 3.0), (3.0, 3.0))
    assert "outside the map" in nav.reachable((1.0, 3.0), (9.0, 3.0))
    assert nav.reachable((1.0, 1.0), (1.0, 5.0)) is None


def test_the_vehicle_waits_at_unseen_space_and_goes_on_once_it_is_seen():
    grid = OccupancyGrid(GridSpec(size_m=(8.0, 8.0)))
    nav = Navigator(grid, v_max_m_s=1.0, a_max_m_s2=1.0)
    # the camera at (1, 4) looking north has seen free space up to n = 3 only
    nav.update_map(np.array([[3.0, 4.0, 0.0]]), (1.0, 4.0, -1.0))
    assert nav.plan(0.0, (1.0, 4.0, -1.0), (7.0, 4.0, -1.0))
    trace, _ = _follow(nav, 0.0, 10.0)
    assert nav.waits > 0 and not nav.done(10.0)
    assert trace[:, 0].max() < 3.0 - 0.3  # stopped short of the unseen cells
    nav.update_map(np.array([[7.5, 4.0, 0.0]]), (2.5, 4.0, -1.0))  # now seen to n = 7.5
    trace, t_end = _follow(nav, 10.0, 20.0)
    assert nav.done(t_end) and trace[-1][0] == pytest.approx(7.0)
    assert nav.heading_hint is None or abs(nav.heading_hint) < 0.1  # looking north


def test_navigator_routes_keep_the_preferred_clearance_where_there_is_room():
    grid = OccupancyGrid(GridSpec(origin_ne=(0.0, 0.0), size_m=(4.0, 8.0)))
    grid.logodds[:, :] = -1.0
    grid.logodds[0, :] = grid.logodds[-1, :] = 3.0  # corridor walls at n = 0 and 4 m
    grid.logodds[:28, 40] = 3.0  # a wall from the north side to 2.8 m at e = 4 m
    nav = Navigator(grid, require_seen=False)
    start, goal = np.array([2.0, 1.0]), np.array([2.0, 7.0])
    dist = nav.clearance()

    def least_clearance(route):
        least = np.inf
        for a, b in itertools.pairwise(route):
            ca, cb = grid.cell(*a), grid.cell(*b)
            least = min(least, min(dist[r, c] for r, c in supercover(*ca, *cb)))
        return least

    wide = nav.route(start, goal)  # the default: 0.5 m where there is room
    tight = nav.route(start, goal, prefer_m=nav.radius_m)  # the shortest at the radius
    assert least_clearance(wide) >= nav.prefer_clearance_m - 0.1  # round the wall's end
    assert least_clearance(tight) < nav.prefer_clearance_m - 0.1  # the shortest hugs it
    assert nav.radius_m == 0.35 and nav.prefer_clearance_m == 0.5  # route() restored them


def test_a_creep_speed_goes_on_into_unseen_space_a_monocular_map_needs_motion_for():
    grid = OccupancyGrid(GridSpec(size_m=(8.0, 8.0)))
    nav = Navigator(grid, v_max_m_s=1.0, a_max_m_s2=1.0, creep_m_s=0.2)
    nav.update_map(np.array([[3.0, 4.0, 0.0]]), (1.0, 4.0, -1.0))  # seen to n = 3 only
    assert nav.plan(0.0, (1.0, 4.0, -1.0), (7.0, 4.0, -1.0))
    trace, _ = _follow(nav, 0.0, 20.0)
    assert nav.waits > 0  # slowed where it had not seen ...
    assert trace[:, 0].max() > 3.5  # ... but went on, at the creep speed, not stopped
    speeds = np.linalg.norm(np.diff(trace[:, :2], axis=0), axis=1) / 0.05
    unseen = trace[1:, 0] > 3.0
    assert unseen.any() and speeds[unseen].max() < 0.2 + 1e-6  # creeping, not flying


def _seen_except(grid, unseen):
    """Every cell seen free but those for which ``unseen(n, e)`` is true."""
    rows, cols = grid.logodds.shape
    for r in range(rows):
        for c in range(cols):
            n, e = grid.center(r, c)
            if not unseen(n, e):
                grid.mark_free(n, e, 0.01)


def test_gaze_turns_the_camera_toward_unseen_cells_beside_the_path_ahead():
    def patch(n, e):  # unseen cells east of the path, 1.5-2.0 m ahead of the start
        return 2.5 <= n <= 3.0 and 4.3 <= e <= 4.6

    looks = {}
    for gaze in (False, True):
        grid = OccupancyGrid(GridSpec(size_m=(8.0, 8.0)))
        _seen_except(grid, patch)
        nav = Navigator(grid, v_max_m_s=1.0, a_max_m_s2=1.0, gaze_unseen=gaze)
        assert nav.plan(0.0, (1.0, 4.0, -1.0), (7.0, 4.0, -1.0))
        looks[gaze] = nav.heading_hint
    assert abs(looks[False]) < 0.05  # along the path: north
    assert 0.2 < looks[True] <= GAZE_MAX_OFF_RAD + 1e-9  # toward the patch, east of north
    grid = OccupancyGrid(GridSpec(size_m=(8.0, 8.0)))
    _seen_except(grid, lambda n, e: False)  # all seen: nothing to look at but the path
    nav = Navigator(grid, v_max_m_s=1.0, a_max_m_s2=1.0, gaze_unseen=True)
    assert nav.plan(0.0, (1.0, 4.0, -1.0), (7.0, 4.0, -1.0))
    assert abs(nav.heading_hint) < 0.05


def _doorway(hits_in_door):
    """A wall across an 8 x 8 m map at n = 4 m, seen well (saturated), with a 1.4 m doorway
    at e = 3.3 .. 4.7 m that two cells of ``hits_in_door`` hits each close (landmarks placed
    beyond a wall's end); the rest of the map seen free."""
    grid = OccupancyGrid(GridSpec(size_m=(8.0, 8.0)), occupied_logodds=1.2)
    _seen_except(grid, lambda n, e: False)
    row = grid.cell(4.0, 0.0)[0]
    grid.logodds[row, :] = L_MAX
    door = slice(grid.cell(0.0, 3.3)[1], grid.cell(0.0, 4.7)[1])
    grid.logodds[row, door] = 0.0
    for e in (3.75, 4.25):
        grid.logodds[row, grid.cell(0.0, e)[1]] = hits_in_door * L_HIT
    return grid


def test_walls_of_few_hits_are_doubted_when_nothing_else_leaves_a_way():
    start, goal = (1.0, 4.0, -1.0), (7.0, 4.0, -1.0)
    nav = Navigator(_doorway(2), creep_m_s=0.2)  # without doubt: the doorway is shut
    assert not nav.plan(0.0, start, goal) and "no path" in nav.reason
    nav = Navigator(_doorway(2), creep_m_s=0.2, doubt_hits=3)
    assert nav.plan(0.0, start, goal) and nav.doubting and nav.doubts == 1
    # within the radius of the doubted cells is unseen to the governor: the vehicle slows
    # 0.4 m before (n = 3.65 - 0.4) and creeps on ...
    trace, t = _follow(nav, 0.0, 5.0)
    speeds = np.linalg.norm(np.diff(trace[:, :2], axis=0), axis=1) / 0.05
    assert nav.waits > 0 and 3.4 < trace[-1][0] < 3.9
    assert speeds[trace[1:, 0] > 3.4].max() < 0.2 + 1e-6
    # ... and looks again: more hits confirm the wall, and the leg ends short of it
    for _ in range(2):
        nav.update_map(np.array([[4.02, 3.75, -1.0], [4.02, 4.25, -1.0]]),
                       (trace[-1][0], 4.0, -1.0))
    _follow(nav, t, 2.0)
    assert nav.leg is None and "no path" in nav.reason and not nav.doubting
    # a firm wall (4 hits) is not doubted at all
    nav = Navigator(_doorway(4), creep_m_s=0.2, doubt_hits=3)
    assert not nav.plan(0.0, start, goal) and nav.doubts == 0


def test_a_doubted_wall_that_rays_clear_is_flown_through_as_free_space():
    grid = _doorway(2)
    nav = Navigator(grid, v_max_m_s=1.0, a_max_m_s2=1.0, creep_m_s=0.2, doubt_hits=3)
    assert nav.plan(0.0, (1.0, 4.0, -1.0), (7.0, 4.0, -1.0)) and nav.doubting
    _, t = _follow(nav, 0.0, 3.0)
    for _ in range(6):  # rays to the far side pass through the doubted cell
        nav.update_map(np.array([[7.9, 3.75, 0.0], [7.9, 4.25, 0.0]]), (2.5, 4.0, -1.0))
    trace, t_end = _follow(nav, t, 30.0)
    assert not nav.doubting  # the map leaves a way again: planned on it as it is
    assert nav.done(t_end) and trace[-1][0] == pytest.approx(7.0)


def _wall_with_unseen_end(gap_top_row: int = 39):
    """A 4 x 8 m corridor seen free, walls along n = 0 and at row ``gap_top_row``, and a
    wall from n = 0 to 2.4 m at e = 4 m of which only the part to 2.0 m is mapped: the
    cells round its last 0.4 m (n 2.0 .. 3.0, e 3.6 .. 4.4) nobody has seen."""
    grid = OccupancyGrid(GridSpec(origin_ne=(0.0, 0.0), size_m=(4.0, 8.0)))
    grid.logodds[:, :] = -1.0
    grid.logodds[0, :] = grid.logodds[gap_top_row:, :] = 3.0
    grid.logodds[:20, 40] = 3.0
    grid.logodds[20:30, 36:45] = 0.0
    return grid


def test_unseen_cells_beside_a_wall_are_kept_clear_of_as_if_the_wall_went_on():
    true_end = np.array([2.4, 4.0])

    def nearest_to_end(route):
        pts = np.concatenate([np.linspace(a, b, 50) for a, b in itertools.pairwise(route)])
        return float(np.min(np.linalg.norm(pts - true_end, axis=1)))

    start, goal = np.array([1.5, 1.0]), np.array([1.5, 7.0])
    plain = Navigator(_wall_with_unseen_end(), require_seen=False).route(start, goal)
    wary = Navigator(_wall_with_unseen_end(), require_seen=False,
                     unseen_wall_m=0.5).route(start, goal)
    assert plain is not None and wary is not None
    assert nearest_to_end(plain) < 0.3  # round the mapped end: through the real one's margin
    assert nearest_to_end(wary) >= 0.4  # round the end as if the wall went on 0.5 m
    # a soft rule: a gap that only the unseen cells narrow is still flown through
    narrow = Navigator(_wall_with_unseen_end(gap_top_row=30), require_seen=False,
                       unseen_wall_m=0.5)
    route = narrow.route(start, goal)
    assert route is not None and route[:, 0].max() > 2.0
