"""Navigator: plan on the occupancy grid, follow a timed trajectory, replan as the map grows.

The mission executor asks it for a path to each waypoint and for the setpoint to stream
(position + velocity feed-forward, at the executor's 20 Hz). It replans at ``replan_hz``
(1 Hz) and at once when new map evidence blocks the rest of the current path; a new plan
replaces the current trajectory only when the old one is blocked or the new one is at least
``switch_gain`` shorter, so that a growing map does not make the vehicle stop and go. The
new trajectory starts at the current setpoint with the current speed along its first
segment (no setpoint jump). Altitude moves linearly with progress along the path.

Planning is optimistic: unknown cells are free (the map says where walls are, not where the
vehicle has been), and a goal that new walls make unreachable stops the segment with a
reason, which the executor reports. A goal that turns out to lie within the inflation
radius of an obstacle (a waypoint drawn next to something the map has only now seen) is
moved to the nearest free cell within ``goal_snap_m``; ``leg.goal`` is where the leg ends.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from companion.mapping.grid import OccupancyGrid
from companion.mapping.planner import shortest_path
from companion.mapping.trajectory import Trajectory, line_of_sight, shortcut, time_path

VEHICLE_RADIUS_M = 0.2  # airframe: rotor tip to tip / 2 (veg_quad.yaml, 0.4 m span)
MARGIN_M = 0.15


@dataclass
class _Leg:
    goal: tuple[float, float, float]
    start_d: float
    traj: Trajectory
    t0_s: float


class Navigator:
    """Plans and times paths on ``grid``; hands out setpoints."""

    def __init__(self, grid: OccupancyGrid, v_max_m_s: float = 0.8, a_max_m_s2: float = 0.8,
                 radius_m: float = VEHICLE_RADIUS_M + MARGIN_M, replan_hz: float = 1.0,
                 method: str = "astar", switch_gain: float = 0.05,
                 goal_snap_m: float = 0.5) -> None:
        self.grid = grid
        self.v_max = v_max_m_s
        self.a_max = a_max_m_s2
        self.radius_m = radius_m
        self.replan_period_s = 1.0 / replan_hz
        self.method = method
        self.switch_gain = switch_gain
        self.goal_snap_m = goal_snap_m
        self.leg: _Leg | None = None
        self.reason = ""
        self.replans = 0
        self.switches = 0
        self._next_replan_s = 0.0
        self._blocked: np.ndarray | None = None
        self._map_version = -1
        self.map_version = 0  # bump after changing the grid (update_map does)

    # ---- map ----
    def update_map(self, points_ned: np.ndarray, camera_ned: tuple[float, float, float]) -> int:
        """Fuse map points into the grid (see OccupancyGrid.update)."""
        used = self.grid.update(points_ned, camera_ned)
        self.map_version += 1
        return used

    def blocked(self) -> np.ndarray:
        """The inflated grid (cached until the map changes)."""
        if self._blocked is None or self._map_version != self.map_version:
            self._blocked = self.grid.blocked(self.radius_m)
            self._map_version = self.map_version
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
                 ) -> tuple[np.ndarray | None, str]:
        """Vertices from ``start_ne`` to ``goal_ne``. A start inside the inflation margin (the
        vehicle may drift into it) is left by the shortest way out to a free cell first."""
        for what, p in (("start", start_ne), ("goal", goal_ne)):
            why = self.why_not_free(*p)
            if why and (what == "goal" or "outside" in why or self.snap(*p) is None):
                return None, f"{what} {why}"
        exit_ne = self.snap(*start_ne)
        blocked = self.blocked()
        s = self.grid.cell(*exit_ne)
        g = self.grid.cell(*goal_ne)
        path = shortest_path(blocked, s, g, self.method)
        if path is None:
            return None, f"no path from ({start_ne[0]:.2f}, {start_ne[1]:.2f}) to " \
                         f"({goal_ne[0]:.2f}, {goal_ne[1]:.2f})"
        verts = shortcut(path.cells, blocked)
        pts = np.array([self.grid.center(int(r), int(c)) for r, c in verts])
        pts[-1] = goal_ne  # the exact end, not the cell centre
        if exit_ne == tuple(start_ne):
            pts[0] = start_ne
        else:
            pts = np.vstack([start_ne, pts])
        return pts, ""

    def reachable(self, start_ne: tuple[float, float], goal_ne: tuple[float, float]
                  ) -> str | None:
        """Why ``goal_ne`` cannot be reached from ``start_ne`` (None when it can)."""
        pts, why = self._plan_xy(start_ne, goal_ne)
        return None if pts is not None else why

    def plan(self, now_s: float, pos_ned: tuple[float, float, float],
             goal_ned: tuple[float, float, float]) -> bool:
        """Start a leg from ``pos_ned`` to ``goal_ned``; False (and ``reason``) if impossible."""
        snapped = self.snap(*goal_ned[:2])
        if snapped is not None:
            goal_ned = (snapped[0], snapped[1], goal_ned[2])
        pts, why = self._plan_xy(pos_ned[:2], goal_ned[:2])
        if pts is None:
            self.leg, self.reason = None, why
            return False
        self.leg = _Leg(tuple(goal_ned), pos_ned[2], time_path(pts, self.v_max, self.a_max),
                        now_s)
        self.reason = ""
        self._next_replan_s = now_s + self.replan_period_s
        return True

    def _remaining_blocked(self, leg: _Leg, now_s: float) -> bool:
        blocked = self.blocked()
        here, _ = leg.traj.sample(now_s - leg.t0_s)
        i = int(np.searchsorted(leg.traj.t, now_s - leg.t0_s, side="right"))
        pts = [here, *leg.traj.points[i:]]
        cells = [self.grid.cell(*p) for p in pts]
        return any(not line_of_sight(blocked, a, b) for a, b in itertools.pairwise(cells))

    def _replan(self, now_s: float) -> None:
        leg = self.leg
        self.replans += 1
        self._next_replan_s = now_s + self.replan_period_s
        tau = now_s - leg.t0_s
        here, vel = leg.traj.sample(tau)
        remaining = leg.traj.length_m - _arc_at(leg.traj, tau)
        invalid = self._remaining_blocked(leg, now_s)
        goal = self.snap(*leg.goal[:2]) or leg.goal[:2]
        if goal != tuple(leg.goal[:2]):
            invalid = True  # the end of the leg is no longer a free place
            leg.goal = (goal[0], goal[1], leg.goal[2])
        pts, why = self._plan_xy(tuple(here), goal)
        if pts is None:
            if invalid:
                self.leg, self.reason = None, why
            return
        new_len = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        if not invalid and new_len > (1.0 - self.switch_gain) * remaining:
            return  # the current trajectory is still good: no stop-and-go
        u = pts[1] - pts[0] if len(pts) > 1 else np.zeros(2)
        v0 = max(0.0, float(np.dot(vel, u / max(np.linalg.norm(u), 1e-9))))
        frac = _arc_at(leg.traj, tau) / max(leg.traj.length_m, 1e-9)
        d_now = leg.start_d + frac * (leg.goal[2] - leg.start_d)
        self.leg = _Leg(leg.goal, d_now, time_path(pts, self.v_max, self.a_max, v_start=v0),
                        now_s)
        self.switches += 1

    def setpoint(self, now_s: float) -> tuple[tuple[float, float, float],
                                              tuple[float, float, float]] | None:
        """(position, velocity) NED to stream now; None when there is no leg."""
        if self.leg is None:
            return None
        if now_s >= self._next_replan_s or (self._map_version != self.map_version and \
                self._remaining_blocked(self.leg, now_s)):
            self._replan(now_s)
            if self.leg is None:
                return None
        leg = self.leg
        tau = now_s - leg.t0_s
        p, v = leg.traj.sample(tau)
        frac = _arc_at(leg.traj, tau) / max(leg.traj.length_m, 1e-9)
        d = leg.start_d + min(frac, 1.0) * (leg.goal[2] - leg.start_d)
        vd = 0.0
        if leg.traj.duration_s > 0 and tau < leg.traj.duration_s:
            vd = (leg.goal[2] - leg.start_d) / leg.traj.duration_s
        return (float(p[0]), float(p[1]), d), (float(v[0]), float(v[1]), vd)

    def done(self, now_s: float) -> bool:
        """Has the current leg's trajectory run to its end?"""
        return self.leg is not None and now_s - self.leg.t0_s >= self.leg.traj.duration_s


def _arc_at(traj: Trajectory, tau: float) -> float:
    """Arc length covered ``tau`` seconds into ``traj``."""
    if tau <= 0:
        return 0.0
    if tau >= traj.duration_s:
        return traj.length_m
    p, _ = traj.sample(tau)
    i = int(np.searchsorted(traj.t, tau, side="right") - 1)
    return float(traj.s[i] + math.dist(p, traj.points[i]))
