"""Grid path -> smooth, dynamically feasible trajectory.

1. Shortcutting: from each kept vertex, jump to the furthest later path cell in line of
   sight on the inflated grid (the "string pulling" of any-angle planning; Botea et al.,
   2004 post-smoothing), checked with a supercover of the segment so no blocked cell is
   crossed, not even at a corner. With a clearance map, a jump must also keep as far from
   obstacles as the cells it joins (capped at the preferred clearance), so a path planned
   through corridor centres is not pulled back against the corners.
2. Timing: a velocity profile along the arc length with |v| <= v_max and |a_t| <= a_max,
   by the forward/backward pass of time-optimal path parameterisation (Bobrow, Dubowsky &
   Gibson, 1985, reduced to point-mass limits): the speed at a corner of turn angle theta is
   capped at v_max cos^2(theta / 2) (a straight line keeps v_max, a right angle half of
   it, a U-turn stops), the forward pass enforces v_{i+1}^2 <= v_i^2 + 2 a ds, the backward
   pass the same in reverse, and each segment is a trapezoid between its end speeds.

Positions are north/east in metres; altitude is planned by the caller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def supercover(r0: int, c0: int, r1: int, c1: int) -> list[tuple[int, int]]:
    """Every cell a straight segment between two cell centres touches (Amanatides & Woo)."""
    cells = [(r0, c0)]
    dr, dc = r1 - r0, c1 - c0
    nr, nc = abs(dr), abs(dc)
    sr, sc = (1 if dr > 0 else -1), (1 if dc > 0 else -1)
    r, c, ir, ic = r0, c0, 0, 0
    while ir < nr or ic < nc:
        # compare (ir + 0.5) / nr with (ic + 0.5) / nc without division
        decision = (1 + 2 * ir) * nc - (1 + 2 * ic) * nr
        if decision == 0:  # through a corner: both neighbours are touched
            cells += [(r + sr, c), (r, c + sc)]
            r, c, ir, ic = r + sr, c + sc, ir + 1, ic + 1
        elif decision < 0:
            r, ir = r + sr, ir + 1
        else:
            c, ic = c + sc, ic + 1
        cells.append((r, c))
    return cells


def line_of_sight(blocked: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Is the segment between cell centres ``a`` and ``b`` clear of blocked cells?"""
    rows, cols = blocked.shape
    for r, c in supercover(int(a[0]), int(a[1]), int(b[0]), int(b[1])):
        if not (0 <= r < rows and 0 <= c < cols) or blocked[r, c]:
            return False
    return True


def keeps_clearance(clearance_m: np.ndarray, a: tuple[int, int], b: tuple[int, int],
                    prefer_m: float, tol_m: float) -> bool:
    """Does the segment between cell centres ``a`` and ``b`` stay as far from obstacles as
    its ends do (less ``tol_m``), or at least ``prefer_m`` away?"""
    need = min(prefer_m, clearance_m[a], clearance_m[b]) - tol_m
    rows, cols = clearance_m.shape
    for r, c in supercover(int(a[0]), int(a[1]), int(b[0]), int(b[1])):
        if not (0 <= r < rows and 0 <= c < cols) or clearance_m[r, c] < need:
            return False
    return True


def shortcut(cells: np.ndarray, blocked: np.ndarray, clearance_m: np.ndarray | None = None,
             prefer_m: float = 0.0, tol_m: float = 0.0) -> np.ndarray:
    """The vertices of the path after string pulling (first and last cell kept); with
    ``clearance_m``, jumps that come closer to obstacles than their ends (or ``prefer_m``)
    are refused (see :func:`keeps_clearance`)."""
    cells = np.asarray(cells)
    if len(cells) <= 2:
        return cells.copy()

    def visible(a: tuple[int, int], b: tuple[int, int]) -> bool:
        return line_of_sight(blocked, a, b) and (
            clearance_m is None or keeps_clearance(clearance_m, a, b, prefer_m, tol_m))

    out = [0]
    i = 0
    while i < len(cells) - 1:
        j = len(cells) - 1
        while j > i + 1 and not visible(tuple(cells[i]), tuple(cells[j])):
            j -= 1
        out.append(j)
        i = j
    return cells[out]


@dataclass
class Trajectory:
    """A timed polyline: sample it for position and velocity setpoints."""

    points: np.ndarray  # (k, 2) vertices [m]
    s: np.ndarray  # arc length at each vertex [m]
    v: np.ndarray  # speed at each vertex [m/s]
    t: np.ndarray  # time at each vertex [s]
    a_max: float
    profiles: np.ndarray  # (k-1, 4) per segment: peak speed, accel, cruise, decel times
    v_max: float = math.inf

    @property
    def duration_s(self) -> float:
        """Time from the first vertex to the last."""
        return float(self.t[-1])

    @property
    def length_m(self) -> float:
        """Path length."""
        return float(self.s[-1])

    def position_at(self, s_m: float) -> np.ndarray:
        """The point ``s_m`` metres along the path (clamped to its ends)."""
        if len(self.points) == 1 or s_m <= 0.0:
            return self.points[0].copy()
        if s_m >= self.s[-1]:
            return self.points[-1].copy()
        i = int(np.searchsorted(self.s, s_m, side="right") - 1)
        f = (s_m - self.s[i]) / max(self.s[i + 1] - self.s[i], 1e-12)
        return self.points[i] + f * (self.points[i + 1] - self.points[i])

    def tangent_at(self, s_m: float) -> np.ndarray:
        """Unit direction of travel at ``s_m`` (zero for a single point)."""
        if len(self.points) == 1:
            return np.zeros(2)
        i = int(np.clip(np.searchsorted(self.s, s_m, side="right") - 1, 0, len(self.s) - 2))
        d = self.points[i + 1] - self.points[i]
        return d / max(float(np.linalg.norm(d)), 1e-12)

    def speed_limit_at(self, s_m: float) -> float:
        """The highest speed at ``s_m`` from which the vertices ahead can still be met at
        their speeds with a_max (v^2 = v_j^2 + 2 a (s_j - s)), within v_max. Speeding up is
        the follower's limit (v += a dt), not this one's."""
        if len(self.points) == 1 or s_m >= self.s[-1]:
            return 0.0
        i = int(np.clip(np.searchsorted(self.s, s_m, side="right") - 1, 0, len(self.s) - 2))
        ahead = self.v[i + 1:] ** 2 + 2 * self.a_max * np.maximum(self.s[i + 1:] - s_m, 0.0)
        return float(min(self.v_max, math.sqrt(float(ahead.min()))))

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) at time ``t_s`` (held at the ends)."""
        if t_s <= 0.0 or len(self.points) == 1:
            return self.points[0].copy(), np.zeros(2)
        if t_s >= self.t[-1]:
            return self.points[-1].copy(), np.zeros(2)
        i = int(np.searchsorted(self.t, t_s, side="right") - 1)
        ds, dist = _segment_progress(self.v[i], self.s[i + 1] - self.s[i], self.a_max,
                                     self.profiles[i], t_s - self.t[i])
        d = self.points[i + 1] - self.points[i]
        u = d / max(float(np.linalg.norm(d)), 1e-12)
        return self.points[i] + u * dist, u * ds


def _trapezoid(v0: float, v1: float, length: float, v_max: float, a: float
               ) -> tuple[float, float, float, float]:
    """(peak speed, accel time, cruise time, decel time) of one segment."""
    vp = min(v_max, math.sqrt(max((2 * a * length + v0 * v0 + v1 * v1) / 2, 0.0)))
    t1, t3 = (vp - v0) / a, (vp - v1) / a
    d1, d3 = (vp * vp - v0 * v0) / (2 * a), (vp * vp - v1 * v1) / (2 * a)
    t2 = max(length - d1 - d3, 0.0) / vp if vp > 0 else 0.0
    return vp, max(t1, 0.0), t2, max(t3, 0.0)


def _segment_progress(v0: float, length: float, a: float, profile: np.ndarray, tau: float
                      ) -> tuple[float, float]:
    """(speed, distance) ``tau`` seconds into a segment with trapezoid ``profile``."""
    vp, t1, t2, t3 = (float(x) for x in profile)
    if tau < t1:
        return v0 + a * tau, v0 * tau + 0.5 * a * tau * tau
    d1 = v0 * t1 + 0.5 * a * t1 * t1
    if tau < t1 + t2:
        return vp, d1 + vp * (tau - t1)
    u = min(tau - t1 - t2, t3)
    return vp - a * u, min(d1 + vp * t2 + vp * u - 0.5 * a * u * u, length)


def time_path(points: np.ndarray, v_max: float, a_max: float, v_start: float = 0.0
              ) -> Trajectory:
    """Time a polyline [m] from ``v_start`` (along its first segment) to rest, under speed
    and acceleration limits."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])  # drop repeated vertices
    pts = pts[keep]
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    n = len(pts)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    v = np.full(n, v_max)
    v[0], v[-1] = min(max(v_start, 0.0), v_max), 0.0
    for i in range(1, n - 1):
        a_in, a_out = pts[i] - pts[i - 1], pts[i + 1] - pts[i]
        cos_t = float(np.dot(a_in, a_out) / (np.linalg.norm(a_in) * np.linalg.norm(a_out)))
        theta = math.acos(max(-1.0, min(1.0, cos_t)))
        v[i] = v_max * math.cos(theta / 2) ** 2
    for i in range(1, n):  # forward: reachable from the speed before
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * a_max * seg[i - 1]))
    for i in range(n - 2, -1, -1):  # backward: able to slow down for the speed after
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * a_max * seg[i]))
    t = np.zeros(n)
    profiles = np.zeros((max(n - 1, 0), 4))
    for i in range(n - 1):
        profiles[i] = _trapezoid(v[i], v[i + 1], seg[i], v_max, a_max)
        t[i + 1] = t[i] + profiles[i, 1:].sum()
    return Trajectory(pts, s, v, t, a_max, profiles, v_max)
