"""Navigator: plan on the occupancy grid, follow the path, replan as the map grows.

The mission executor asks it for a path to each waypoint and for the setpoint to stream
(position + velocity feed-forward, at the executor's 20 Hz) and the heading to hold. The
path is followed by arc length ``s``: the speed is the lowest of the path's speed profile
(v_max, corner speeds, a_max; companion.mapping.trajectory), the speed from which the
vehicle can still stop inside *observed* free space along the path (v = sqrt(2 a d), d the
distance to the first cell on the path nobody has seen yet, less a margin: "look before
you move", as PX4's collision prevention refuses to move into directions without data),
and the last speed plus a_max dt. The heading hint points at the path ``look_ahead_m``
ahead, so the forward camera turns round a corner before the vehicle goes round it; with
``gaze_unseen`` it turns (up to 30 deg off that) toward the first cells nobody has seen
beside the path ahead: a forward camera 62 deg wide passes a wall's end head-on or at a
grazing angle, never with the parallax that maps it, and the path then rounds the end
through cells the map holds unknown (``veg bench maze --nav vio``: most failed trials hit a
wall there).

It replans at ``replan_hz`` (1 Hz) and at once when new map evidence blocks the rest of the
path; a new plan replaces the current one only when the old one is blocked or the new one
is at least ``switch_gain`` shorter, and it starts at the current setpoint with the current
speed (no setpoint jump). Altitude moves linearly with progress along the path.

Planning is optimistic: unknown cells are free for the planner (the governor keeps the
vehicle out of them until they are seen). A goal that new walls make unreachable ends the
leg with a reason, which the executor reports. A goal within the inflation radius of an
obstacle (a waypoint drawn next to something the map has only now seen) is moved to the
nearest free cell within ``goal_snap_m``; ``leg.goal`` is where the leg ends; a start in the
margin is left by the shortest way out first.

With ``doubt_hits`` (a map from VIO's landmarks), a goal that no way leads to is not given
up at once: the walls held by at most that many hits are doubted, and the leg is planned as
if they were unseen. The governor then treats the cells only the doubt makes free as unseen
(the vehicle creeps up to them, the gaze turns to them), so the camera looks again: rays to
what lies behind clear a false wall, more hits confirm a real one, and the leg ends as
before (a real wall doubted is a wall the vehicle creeps up to at ``creep_m_s`` and then
confirms: about half of a VIO map's real wall cells hold no more than 3 hits too). Why: a
landmark on a wall's end, seen against the wall behind it, is placed beyond the end along
the ray, and two or three such hits closed the only way round it (``veg bench maze --nav
vio``, seeds 13 and 17: each a doorway shut by two cells of 2-3 hits). ROS's move_base
clears its costmap in a like recovery behaviour; here only weak evidence is doubted, and
only when nothing else leaves a way.

Paths keep ``prefer_clearance_m`` (0.5 m) from obstacles where the corridors allow and the
radius (0.35 m) only where they do not (planner.clearance_path): a vehicle that loses a rotor
strays up to ~0.6 m in the first second, and one flying 0.35 m from a wall had no room for it
(``veg bench faults``, maze: 9/10 recovered with 0.5 m legs, 8/10 with shortest-path legs,
``--clearance 0.35``). ``prefer_clearance_m`` equal to the radius gives the shortest paths.
With ``unseen_wall_m`` (a map from VIO's landmarks) the preferred clearance is kept from the
unseen cells within that distance of a wall as well, as if the wall went on there (only the
cost and the shortcuts see them, never the hard radius): a wall's last decimetres, passed
head-on or at a grazing angle, hold no landmark, and paths rounding the end the map shows
struck the end that was really there (``veg bench maze --nav vio``: four of the five failed
trials at one commit, each within 0.2 m of a maze corner point).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from companion.mapping.grid import L_HIT, OccupancyGrid, clearance
from companion.mapping.planner import clearance_path, shortest_path
from companion.mapping.trajectory import Trajectory, shortcut, supercover, time_path

VEHICLE_RADIUS_M = 0.2  # airframe half-size (SITL's collision box: 0.16 m half-side, 0.226 m
# half-diagonal; the margin below covers the rest and the tracking error)
MARGIN_M = 0.15
UNSEEN_MARGIN_M = 0.4  # stop this far short of the first unseen cell on the path
PREFERRED_CLEARANCE_M = 0.5  # where the corridors allow (module notes)
GAZE_HORIZON_M = 1.5  # with gaze_unseen: look for unseen cells beside this much path ahead
GAZE_MAX_OFF_RAD = math.radians(30.0)  # ... and turn at most this far off the path to them
# (60 deg: 11/20 mazes on VIO, as without; 30 deg: 14/20; the yawing costs VIO parallax)


@dataclass
class _Leg:
    goal: tuple[float, float, float]
    start_d: float
    traj: Trajectory
    s: float = 0.0
    v: float = 0.0
    t_last: float | None = None
    exit_m: float = 0.0  # length of the exit segment out of an obstacle's margin (0: none)


class Navigator:
    """Plans paths on ``grid`` and hands out setpoints along them."""

    def __init__(self, grid: OccupancyGrid, v_max_m_s: float = 0.8, a_max_m_s2: float = 0.8,
                 radius_m: float = VEHICLE_RADIUS_M + MARGIN_M, replan_hz: float = 1.0,
                 method: str = "astar", switch_gain: float = 0.05,
                 goal_snap_m: float = 0.5, look_ahead_m: float = 0.8,
                 require_seen: bool = True,
                 prefer_clearance_m: float = PREFERRED_CLEARANCE_M,
                 creep_m_s: float = 0.0, gaze_unseen: bool = False,
                 doubt_hits: int = 0, unseen_wall_m: float = 0.0) -> None:
        self.grid = grid
        # unseen cells this near a wall count as wall for the preferred clearance (module
        # notes; 0: not)
        self.unseen_wall_m = unseen_wall_m
        self.gaze_unseen = gaze_unseen
        self.v_max = v_max_m_s
        self.a_max = a_max_m_s2
        self.radius_m = radius_m
        self.prefer_clearance_m = prefer_clearance_m
        self.known_only = False  # plan through cells seen free only (route(known_only=True))
        self.replan_period_s = 1.0 / replan_hz
        self.method = method
        self.switch_gain = switch_gain
        self.goal_snap_m = goal_snap_m
        self.look_ahead_m = look_ahead_m
        self.require_seen = require_seen
        # the least speed into unseen space: a monocular map (VIO) grows only while the
        # camera translates (parallax), so waiting for it to be seen can wait forever
        self.creep_m_s = creep_m_s
        # walls held by at most this many hits are doubted when nothing else leaves a way
        # to the goal (module notes; 0: never)
        self.doubt_hits = doubt_hits
        self.doubting = False  # the current leg goes through doubted walls
        self.doubts = 0  # plans that needed doubted walls
        self.leg: _Leg | None = None
        self.reason = ""
        self.replans = 0
        self.switches = 0
        self.waits = 0  # setpoints slowed by unseen space ahead
        self.heading_hint: float | None = None
        self.acc_ff = (0.0, 0.0, 0.0)  # acceleration feed-forward of the last setpoint
        self._next_replan_s = 0.0
        # (known_only, doubting) -> (map version, clearance)
        self._clearance: dict[tuple[bool, bool], tuple[int, np.ndarray]] = {}
        self._blocked_key: tuple | None = None
        self._blocked: np.ndarray | None = None
        self.map_version = 0  # bump after changing the grid (update_map does)
        self._checked_version = 0  # map version the path was last checked against

    # ---- map ----
    def update_map(self, points_ned: np.ndarray, camera_ned: tuple[float, float, float],
                   free_ends_ned: np.ndarray | None = None) -> int:
        """Fuse map points (and free rays) into the grid (see OccupancyGrid.update)."""
        used = self.grid.update(points_ned, camera_ned, free_ends_ned)
        self.map_version += 1
        return used

    def add_object(self, n: float, e: float, radius_m: float,
                   seen_from_ne: tuple[float, float] | None = None) -> int:
        """Fuse an object the detector sees (its footprint centre and radius) into the grid
        as an obstacle (see OccupancyGrid.mark_footprint); returns the cells marked. Seen
        from ``seen_from_ne``, a footprint behind a mapped wall is refused (0): the camera
        cannot see the floor there, so the box's ground point is wrong."""
        g = self.grid
        if seen_from_ne is not None:
            reach = math.dist(seen_from_ne, (n, e))
            near = reach - radius_m - g.spec.cell_m  # the ray before the footprint's edge
            if near > 0:
                k = near / max(reach, 1e-9)
                end = (seen_from_ne[0] + k * (n - seen_from_ne[0]),
                       seen_from_ne[1] + k * (e - seen_from_ne[1]))
                if g.line_occupied(seen_from_ne, end):
                    return 0
        marked = g.mark_footprint(n, e, radius_m)
        self.map_version += 1
        return marked

    def clearance(self, doubting: bool | None = None) -> np.ndarray:
        """Distance from each cell to the nearest obstacle [m] (with ``known_only``, to the
        nearest unseen cell too; ``doubting``, by default whether the current plan does:
        walls of at most ``doubt_hits`` hits are not obstacles), cached until the map
        changes."""
        doubting = self.doubting if doubting is None else doubting
        key = (self.known_only, doubting)
        version, dist = self._clearance.get(key, (-1, None))
        if version != self.map_version:
            # a doubted wall: below halfway between doubt_hits hits and one more
            firm = (self.doubt_hits + 0.5) * L_HIT if doubting else None
            dist = self.grid.clearance_m(unknown_is_free=not self.known_only,
                                         min_logodds=firm)
            self._clearance[key] = (self.map_version, dist)
        return dist

    def preferred_clearance(self) -> np.ndarray:
        """The distances the path's preferred clearance is kept on: :meth:`clearance`, and
        with ``unseen_wall_m`` to the unseen cells that near a wall too (a wall may go on
        where nobody has seen: the module notes)."""
        dist = self.clearance()
        if self.unseen_wall_m <= 0.0:
            return dist
        maybe = (self.grid.logodds == 0.0) & (dist <= self.unseen_wall_m + 1e-9)
        return clearance((dist <= 1e-9) | maybe, self.grid.spec.cell_m)

    def unseen(self) -> np.ndarray:
        """Cells nobody has seen; while doubting, also the cells only the doubt makes free
        (within the radius of a doubted wall): the governor slows for them and the gaze
        turns to them, so the vehicle creeps up to the doubted wall and looks again. Not
        cached: the vehicle's own disc (OccupancyGrid.mark_free) turns cells seen between
        map updates."""
        unseen = self.grid.logodds == 0.0
        if self.doubting:
            unseen |= (self.clearance(doubting=False) <= self.radius_m + 1e-9) & ~self.blocked()
        return unseen

    def blocked(self) -> np.ndarray:
        """The inflated grid: cells within the navigator's radius of an obstacle (cached
        until the map, the radius, ``known_only`` or doubting changes)."""
        key = (self.map_version, self.radius_m, self.known_only, self.doubting)
        if self._blocked_key != key:
            self._blocked = self.clearance() <= self.radius_m + 1e-9
            self._blocked_key = key
        return self._blocked

    def why_not_free(self, n: float, e: float) -> str | None:
        """Why the vehicle's centre cannot be at (n, e), or None if it can."""
        r, c = self.grid.cell(n, e)
        if not self.grid.inside(r, c):
            return f"({n:.2f}, {e:.2f}) is outside the map"
        if self.blocked()[r, c]:
            return f"({n:.2f}, {e:.2f}) is within {self.radius_m:.2f} m of an obstacle"
        return None

    def snap(self, n: float, e: float) -> tuple[float, float] | None:
        """The nearest free position to (n, e) within ``goal_snap_m`` (itself if free)."""
        if self.why_not_free(n, e) is None:
            return n, e
        blocked = self.blocked()
        r0, c0 = self.grid.cell(n, e)
        k = int(np.ceil(self.goal_snap_m / self.grid.spec.cell_m))
        best, best_d = None, np.inf
        for r in range(r0 - k, r0 + k + 1):
            for c in range(c0 - k, c0 + k + 1):
                if not self.grid.inside(r, c) or blocked[r, c]:
                    continue
                cn, ce = self.grid.center(r, c)
                d = math.hypot(cn - n, ce - e)
                if d <= self.goal_snap_m and d < best_d:
                    best, best_d = (cn, ce), d
        return best

    # ---- planning ----
    def _plan_xy(self, start_ne: tuple[float, float], goal_ne: tuple[float, float]
                 ) -> tuple[np.ndarray | None, str, float]:
        """(vertices from ``start_ne`` to ``goal_ne``, why not, length of the exit segment out
        of an obstacle's margin the start is in: 0 when it is not; see the module notes)."""
        for what, p in (("start", start_ne), ("goal", goal_ne)):
            why = self.why_not_free(*p)
            if why and (what == "goal" or "outside" in why or self.snap(*p) is None):
                return None, f"{what} {why}", 0.0
        exit_ne = self.snap(*start_ne)
        dist, blocked = self.clearance(), self.blocked()
        a, b = self.grid.cell(*exit_ne), self.grid.cell(*goal_ne)
        wide = self.prefer_clearance_m > self.radius_m
        soft = self.preferred_clearance() if wide else dist
        path = (clearance_path(dist, a, b, self.radius_m, self.prefer_clearance_m,
                               prefer_clearance_m=soft) if wide
                else shortest_path(blocked, a, b, self.method))
        if path is None:
            return None, f"no path from ({start_ne[0]:.2f}, {start_ne[1]:.2f}) to " \
                         f"({goal_ne[0]:.2f}, {goal_ne[1]:.2f})", 0.0
        verts = (shortcut(path.cells, blocked, soft, self.prefer_clearance_m,
                          0.5 * self.grid.spec.cell_m) if wide
                 else shortcut(path.cells, blocked))
        pts = np.array([self.grid.center(int(r), int(c)) for r, c in verts])
        pts[-1] = goal_ne  # the exact end, not the cell centre
        if exit_ne == tuple(start_ne):
            pts[0] = start_ne
        else:
            pts = np.vstack([start_ne, pts])
        return pts, "", (0.0 if exit_ne == tuple(start_ne) else math.dist(start_ne, exit_ne))

    def _plan_doubting(self, start_ne: tuple[float, float], goal_ne: tuple[float, float]
                       ) -> tuple[np.ndarray | None, str, float]:
        """:meth:`_plan_xy` on the map as it is; when that leaves no way and ``doubt_hits``
        is set, again with the walls of at most that many hits doubted (``doubting`` says
        which plan it is; the reason is the first plan's)."""
        self.doubting = False
        out = self._plan_xy(start_ne, goal_ne)
        if out[0] is None and self.doubt_hits:
            self.doubting = True
            doubted = self._plan_xy(start_ne, goal_ne)
            if doubted[0] is not None:
                self.doubts += 1
                return doubted
            self.doubting = False
        return out

    def route(self, start_ne: np.ndarray, goal_ne: np.ndarray,
              clearance_m: float | None = None, known_only: bool = False,
              prefer_m: float | None = None) -> np.ndarray | None:
        """Collision-free polyline (k, 2) from ``start_ne`` to ``goal_ne`` on the current map,
        keeping ``clearance_m`` (default: the navigator's radius) from obstacles, and
        ``prefer_m`` (default: the navigator's preferred clearance) where there is room; with
        ``known_only``, through cells seen free only (no optimism about unknown space); None
        when there is none (a :data:`companion.fdi.emergency.RoutePlanner`)."""
        start, goal = tuple(map(float, start_ne)), tuple(map(float, goal_ne))
        kept = self.radius_m, self.prefer_clearance_m, self.known_only, self.doubting
        self.doubting = False
        if clearance_m is not None:
            self.radius_m = clearance_m
        if prefer_m is not None:
            self.prefer_clearance_m = prefer_m
        self.known_only = known_only
        try:
            return self._plan_xy(start, goal)[0]
        finally:
            self.radius_m, self.prefer_clearance_m, self.known_only, self.doubting = kept

    def reachable(self, start_ne: tuple[float, float], goal_ne: tuple[float, float]
                  ) -> str | None:
        """Why ``goal_ne`` cannot be reached from ``start_ne`` (None when it can)."""
        kept, self.doubting = self.doubting, False
        try:
            pts, why, _ = self._plan_xy(start_ne, goal_ne)
        finally:
            self.doubting = kept
        return None if pts is not None else why

    def plan(self, now_s: float, pos_ned: tuple[float, float, float],
             goal_ned: tuple[float, float, float]) -> bool:
        """Start a leg from ``pos_ned`` to ``goal_ned``; False (and ``reason``) if impossible."""
        self.doubting = False
        snapped = self.snap(*goal_ned[:2])
        if snapped is not None:
            goal_ned = (snapped[0], snapped[1], goal_ned[2])
        pts, why, exit_m = self._plan_doubting(pos_ned[:2], goal_ned[:2])
        if pts is None:
            self.leg, self.reason = None, why
            return False
        self.leg = _Leg(tuple(goal_ned), pos_ned[2], time_path(pts, self.v_max, self.a_max),
                        t_last=now_s, exit_m=exit_m)
        self.reason = ""
        self._next_replan_s = now_s + self.replan_period_s
        self.heading_hint = self._hint(self.leg)
        return True

    def _remaining_cells(self, leg: _Leg) -> list[tuple[int, int]]:
        """Grid cells along the rest of the path, in order (supercover of each segment)."""
        here = leg.traj.position_at(leg.s)
        i = int(np.searchsorted(leg.traj.s, leg.s, side="right"))
        pts = [here, *leg.traj.points[i:]]
        cells: list[tuple[int, int]] = []
        for a, b in itertools.pairwise(pts):
            ca, cb = self.grid.cell(*a), self.grid.cell(*b)
            cells += supercover(ca[0], ca[1], cb[0], cb[1])
        return cells

    def _remaining_blocked(self, leg: _Leg) -> bool:
        """Does the rest of the path cross a blocked cell? While the leg is still on its exit
        segment (planned out of an obstacle's margin the start was in), the blocked cells
        before the first free one do not count: counting them would replan forever."""
        blocked = self.blocked()
        rows, cols = blocked.shape
        leaving = leg.exit_m > leg.s
        for r, c in self._remaining_cells(leg):
            if not (0 <= r < rows and 0 <= c < cols):
                return True
            if blocked[r, c]:
                if not leaving:
                    return True
            else:
                leaving = False
        return False

    def _seen_distance(self, leg: _Leg, horizon_m: float) -> float:
        """Distance along the path to the first unseen cell (``horizon_m`` if none before)."""
        known = ~self.unseen()
        here = leg.traj.position_at(leg.s)
        step = self.grid.spec.cell_m * 0.5
        d = step
        while d < horizon_m and leg.s + d < leg.traj.length_m:
            r, c = self.grid.cell(*leg.traj.position_at(leg.s + d))
            if not self.grid.inside(r, c) or not known[r, c]:
                return max(math.dist(here, leg.traj.position_at(leg.s + d)) - step, 0.0)
            d += step
        return horizon_m

    def _replan(self, now_s: float) -> None:
        leg = self.leg
        self.replans += 1
        self._next_replan_s = now_s + self.replan_period_s
        here = leg.traj.position_at(leg.s)
        remaining = leg.traj.length_m - leg.s
        goal = self.snap(*leg.goal[:2]) or leg.goal[:2]
        moved = goal != tuple(leg.goal[:2])  # the end of the leg is no longer a free place
        if moved:
            leg.goal = (goal[0], goal[1], leg.goal[2])
        pts, why, exit_m = self._plan_doubting(tuple(here), goal)
        # is the current path still free, on the map the new plan was made on?
        invalid = moved or self._remaining_blocked(leg)
        if pts is None:
            if invalid:
                self.leg, self.reason = None, why
            return
        new_len = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        if not invalid and new_len > (1.0 - self.switch_gain) * remaining:
            return  # the current path is still good: no stop-and-go
        d_now = self._altitude(leg)
        new = time_path(pts, self.v_max, self.a_max)
        u = new.tangent_at(0.0)
        v0 = max(0.0, float(np.dot(leg.traj.tangent_at(leg.s) * leg.v, u)))
        self.leg = _Leg(leg.goal, d_now, new, 0.0, min(v0, new.speed_limit_at(0.0)), now_s,
                        exit_m)
        self.switches += 1

    def _altitude(self, leg: _Leg) -> float:
        frac = leg.s / leg.traj.length_m if leg.traj.length_m > 0 else 1.0
        return leg.start_d + min(frac, 1.0) * (leg.goal[2] - leg.start_d)

    def _hint(self, leg: _Leg) -> float | None:
        """Heading toward the path ``look_ahead_m`` ahead (None at the end of the path);
        with ``gaze_unseen``, turned (up to GAZE_MAX_OFF_RAD) toward the first unseen cells
        beside the path ahead, so that the camera looks at a wall's end it is about to round
        (the module notes)."""
        here = leg.traj.position_at(leg.s)
        ahead = leg.traj.position_at(min(leg.s + self.look_ahead_m, leg.traj.length_m))
        d = ahead - here
        if float(np.hypot(*d)) < 0.05:
            return None
        base = math.atan2(d[1], d[0])
        spot = self._unseen_beside(leg) if self.gaze_unseen else None
        if spot is None or math.dist(spot, here) < 0.1:
            return base
        off = math.remainder(math.atan2(spot[1] - here[1], spot[0] - here[0]) - base,
                             2 * math.pi)
        return base + max(-GAZE_MAX_OFF_RAD, min(GAZE_MAX_OFF_RAD, off))

    def _unseen_beside(self, leg: _Leg) -> tuple[float, float] | None:
        """Mean position of the unseen cells in the square of half-side radius + 0.1 m round
        the first point of the path 0.3 .. GAZE_HORIZON_M m ahead that has any (None when
        all are seen)."""
        g = self.grid
        cell = g.spec.cell_m
        k = math.ceil((self.radius_m + 0.1) / cell)
        unseen = self.unseen()
        d = 0.3
        while d <= GAZE_HORIZON_M and leg.s + d < leg.traj.length_m:
            r0, c0 = g.cell(*leg.traj.position_at(leg.s + d))
            rows = slice(max(r0 - k, 0), max(r0 + k + 1, 0))
            cols = slice(max(c0 - k, 0), max(c0 + k + 1, 0))
            rr, cc = np.nonzero(unseen[rows, cols])
            if len(rr) >= 3:  # the centre at the mean (fractional) row and column
                return g.center(rows.start + float(np.mean(rr)), cols.start + float(np.mean(cc)))
            d += 2 * cell
        return None

    def setpoint(self, now_s: float) -> tuple[tuple[float, float, float],
                                              tuple[float, float, float]] | None:
        """(position, velocity) NED to stream now; None when there is no leg."""
        if self.leg is None:
            return None
        changed, self._checked_version = (self._checked_version != self.map_version,
                                          self.map_version)
        if now_s >= self._next_replan_s or (changed and self._remaining_blocked(self.leg)):
            self._replan(now_s)
            if self.leg is None:
                return None
        leg = self.leg
        dt = 0.0 if leg.t_last is None else max(now_s - leg.t_last, 0.0)
        leg.t_last = now_s
        v_cap = leg.traj.speed_limit_at(leg.s)
        if self.require_seen:
            stop_m = leg.v * leg.v / (2 * self.a_max) + UNSEEN_MARGIN_M + 0.5
            seen = self._seen_distance(leg, stop_m)
            if seen < stop_m:
                v_seen = max(math.sqrt(2 * self.a_max * max(seen - UNSEEN_MARGIN_M, 0.0)),
                             self.creep_m_s)
                if v_seen < v_cap:
                    v_cap = v_seen
                    self.waits += 1
        v_before = leg.v
        leg.v = min(v_cap, leg.v + self.a_max * dt)
        leg.s = min(leg.s + leg.v * dt, leg.traj.length_m)
        if leg.s >= leg.traj.length_m:
            leg.v = 0.0
        p = leg.traj.position_at(leg.s)
        u = leg.traj.tangent_at(leg.s)
        v = u * leg.v
        # acceleration feed-forward along the path (the FC adds it to its PD output): without
        # it the vehicle lagged its setpoint by up to 0.18 m while speeding up
        a = (leg.v - v_before) / dt if dt > 0 else 0.0
        self.acc_ff = (float(u[0] * a), float(u[1] * a), 0.0)
        self.heading_hint = self._hint(leg)
        d = self._altitude(leg)
        vd = 0.0
        if leg.traj.length_m > 0 and leg.s < leg.traj.length_m:
            vd = (leg.goal[2] - leg.start_d) * leg.v / leg.traj.length_m
        return (float(p[0]), float(p[1]), d), (float(v[0]), float(v[1]), vd)

    def done(self, now_s: float) -> bool:
        """Has the current leg's path been followed to its end?"""
        return self.leg is not None and self.leg.s >= self.leg.traj.length_m
