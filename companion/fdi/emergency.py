"""Emergency landing after a rotor fault: choose a landing zone, route there, descend.

Sans-I/O (DESIGN.md §3): :class:`EmergencyLanding` is given the time and the vehicle's
position and returns the position target (with velocity feed-forward) to stream at 20 Hz;
the flight controller, in motor-loss mode, follows it with the remaining rotors (yaw free)
and falls back to its own descent if the stream stops.

Zone choice:

* ``nearest`` (the paper's rule): the zone nearest by Euclidean distance.
* ``reachable`` (default): zones ranked by the length of the route the planner finds to
  them (a zone behind a wall is far, whatever the straight line says); a zone is feasible
  when the thrust left can hold altitude with a margin and the route fits ``max_range_m``,
  or, when it cannot, when the descent at ``descent_speed`` reaches it before the ground.

Profile: brake the vehicle's own motion to its stopping point (where the route starts),
cruise along the route at altitude (reduced speed after a total loss), then
``z(t) = z0 - v t`` over the zone (the paper's descent) at ``descent_speed_m_s``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from companion.errors import VegError
from companion.fdi.model import RotorModel

#: start (n, e), goal (n, e) -> route polyline (k, 2) including both ends, or None (blocked)
RoutePlanner = Callable[[np.ndarray, np.ndarray], np.ndarray | None]
POLICIES = ("reachable", "nearest")
HERE = "here"  # the zone name when none can be reached: descend in place


@dataclass(frozen=True)
class LandingZone:
    """A place the vehicle may land in an emergency (local NED, metres)."""

    name: str
    north_m: float
    east_m: float


@dataclass(frozen=True)
class EmergencyConfig:
    """Settings of :class:`EmergencyLanding`."""

    policy: str = "reachable"
    cruise_speed_total_m_s: float = 0.5  # after a total rotor loss (spinning, three rotors)
    cruise_speed_partial_m_s: float = 1.0
    descent_speed_m_s: float = 0.5
    max_range_m: float = 30.0
    hold_margin: float = 1.15  # thrust/weight needed to cruise at altitude
    accel_m_s2: float = 0.5  # ramp of the cruise speed
    brake_m_s2: float = 1.0  # the first move: stop the vehicle's own motion, gently


def thrust_to_weight(model: RotorModel, motor: int, loss: float) -> float:
    """Thrust/weight left with rotor ``motor`` at ``1 - loss`` of its thrust.

    Roll and pitch balance about the diagonal through the two healthy side rotors asks the
    damaged rotor's diagonal partner to give no more than the damaged one: the vertical
    thrust left is ``2 T_max + 2 (1 - loss) T_max`` (yaw is let go; airframe file)."""
    if not 0 <= motor < 4:
        raise VegError(f"emergency: motor {motor} is not 0..3")
    t_max = model.kf * model.w_max_rad_s**2
    loss = min(max(loss if loss == loss else 1.0, 0.0), 1.0)
    return (2 * t_max + 2 * (1 - loss) * t_max) / (model.mass_kg * 9.81)


def cruise_speed_m_s(cfg: EmergencyConfig, twr: float) -> float:
    """The route's speed with thrust/weight ``twr`` left (reduced after a total loss)."""
    return cfg.cruise_speed_total_m_s if twr < 1.5 else cfg.cruise_speed_partial_m_s


def reach_m(cfg: EmergencyConfig, twr: float, altitude_m: float, holding_m: float) -> float:
    """How far the vehicle can still go: ``holding_m`` when the thrust left holds altitude
    with the margin, else what it covers at the cruise speed while it sinks to the ground."""
    if twr >= cfg.hold_margin:
        return holding_m
    return max(0.0, altitude_m) / cfg.descent_speed_m_s * cruise_speed_m_s(cfg, twr)


def straight_route(start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The planner for open ground: a straight line."""
    return np.array([start, goal], dtype=float)


#: centre-to-obstacle distance an emergency route keeps where it can: the airframe's corner
#: reaches 0.23 m, and a three-rotor flight, spinning, strays up to ~0.2 m more from its route
#: (``veg bench faults``: route deviation max); the navigator's 0.35 m let one graze a wall
EMERGENCY_CLEARANCE_M = 0.5


def navigator_planner(navigator, clearance_m: float = EMERGENCY_CLEARANCE_M) -> RoutePlanner:
    """A :data:`RoutePlanner` on a :class:`companion.mapping.navigator.Navigator`'s map,
    through space seen free only (a crippled vehicle must not discover a wall): the route
    keeps ``clearance_m`` where the corridors allow it, the navigator's radius elsewhere."""

    def plan(start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        return navigator.route(start, goal, known_only=True, prefer_m=clearance_m)

    return plan


#: centre-to-centre distance a touchdown keeps from an object the camera has placed: the
#: airframe reaches 0.23 m from its centre and a person or a backpack ~0.3 m from theirs; the
#: camera's ground position is off by ~0.4 m (``veg demo``: objects' position error 0.41 m
#: mean) and a three-rotor descent, spinning, lands ~0.4 m from its target (0.44 m there)
OBJECT_CLEARANCE_M = 1.2
#: how far a touchdown in place may move when the thrust left can hold altitude: a sidestep
#: along a straight line, not a flight (that is what the zones are for)
SIDESTEP_MAX_M = 2.0

#: start (n, e), touchdown candidate (n, e) -> may the vehicle move there and land?
SpotCheck = Callable[[np.ndarray, np.ndarray], bool]


def navigator_spot_check(navigator, clearance_m: float = EMERGENCY_CLEARANCE_M) -> SpotCheck:
    """A :data:`SpotCheck` on a :class:`companion.mapping.navigator.Navigator`'s map: the
    candidate's cell is seen free with ``clearance_m`` to the nearest wall or unseen cell
    (as the emergency route keeps: a crippled vehicle must not discover a wall), and the
    straight line to it crosses no occupied cell."""
    cache: dict[str, tuple[int, np.ndarray]] = {}

    def ok(start: np.ndarray, spot: np.ndarray) -> bool:
        grid = navigator.grid
        version, dist = cache.get("d", (-1, None))
        if version != navigator.map_version:  # one distance transform per map
            dist = grid.clearance_m(unknown_is_free=False)
            cache["d"] = (navigator.map_version, dist)
        r, c = grid.cell(float(spot[0]), float(spot[1]))
        return (grid.inside(r, c) and dist[r, c] >= clearance_m
                and not grid.line_occupied(tuple(start), tuple(spot)))

    return ok


def clear_touchdown(here: np.ndarray, objects_ne: np.ndarray, reach_m: float,
                    clearance_m: float = OBJECT_CLEARANCE_M, spot_ok: SpotCheck | None = None,
                    step_m: float = 0.1) -> np.ndarray | None:
    """Where to land instead of ``here`` (n, e) when there is no zone to reach: ``here``
    itself when it is at least ``clearance_m`` from every object in ``objects_ne`` (k, 2: what
    the camera placed on the ground; a crippled vehicle coming down in place must not come
    down on a person or a bag the map, built from walls, does not hold); else the nearest
    point, on rings ``step_m`` apart out to ``reach_m``, that is clear of them and that
    ``spot_ok`` allows, the one farthest from the objects on its ring; None when none is."""
    here = np.asarray(here, dtype=float)[:2]
    objs = np.asarray(objects_ne, dtype=float).reshape(-1, 2)
    if not len(objs):
        return here

    def margin(pts: np.ndarray) -> np.ndarray:
        return np.min(np.linalg.norm(pts[:, None, :] - objs[None], axis=2), axis=1)

    if margin(here[None])[0] >= clearance_m:
        return here
    for r in np.arange(step_m, reach_m + 1e-9, step_m):
        k = max(8, math.ceil(2 * math.pi * r / step_m))
        a = np.arange(k) * (2 * math.pi / k)
        ring = here + r * np.column_stack([np.cos(a), np.sin(a)])
        m = margin(ring)
        for i in np.argsort(-m, kind="stable"):
            if m[i] < clearance_m:
                break
            if spot_ok is None or spot_ok(here, ring[i]):
                return ring[i]
    return None


def _length(route: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())


@dataclass(frozen=True)
class ZoneChoice:
    """The zone chosen and why."""

    zone: LandingZone
    route: np.ndarray
    route_m: float
    euclid_m: float
    feasible: bool
    ranking: list[tuple[str, float]]


def choose_zone(zones: list[LandingZone], pos_ned: np.ndarray, twr: float,
                cfg: EmergencyConfig, planner: RoutePlanner = straight_route) -> ZoneChoice:
    """Pick a landing zone for the vehicle at ``pos_ned`` with thrust/weight ``twr`` left."""
    if not zones:
        raise VegError("emergency: no landing zones configured; the FC descends in place")
    if cfg.policy not in POLICIES:
        raise VegError(f"emergency: unknown policy {cfg.policy!r}; valid: {', '.join(POLICIES)}")
    here = np.asarray(pos_ned[:2], dtype=float)
    reach = reach_m(cfg, twr, -float(pos_ned[2]), cfg.max_range_m)
    options = []
    for z in zones:
        goal = np.array([z.north_m, z.east_m])
        euclid = float(np.linalg.norm(goal - here))
        if cfg.policy == "nearest":
            route, length = straight_route(here, goal), euclid
        else:
            route = planner(here, goal)
            length = _length(route) if route is not None else math.inf
        feasible = length <= reach  # sinking: the ground comes first unless the zone is close
        options.append((z, route, length, euclid, feasible))
    key = 3 if cfg.policy == "nearest" else 2
    ranked = sorted(options, key=lambda o: (not o[4] and cfg.policy != "nearest", o[key]))
    z, route, length, euclid, feasible = ranked[0]
    ranking = [(o[0].name, o[key]) for o in ranked]
    if route is None:  # no zone can be reached: land where the vehicle is
        return ZoneChoice(LandingZone(HERE, *here), np.array([here, here]), 0.0, 0.0, False,
                          ranking)
    return ZoneChoice(z, route, length, euclid, feasible, ranking)


def stopping_point(pos_ned: np.ndarray, vel_ned: np.ndarray | None,
                   cfg: EmergencyConfig) -> np.ndarray:
    """Where the vehicle comes to rest braking at ``cfg.brake_m_s2`` along its horizontal
    motion (NED, altitude kept): plan the emergency route from here. A target stepped back to
    the detection point made a three-rotor vehicle at 1 m/s overshoot by up to 1 m."""
    p = np.asarray(pos_ned, dtype=float).copy()
    if vel_ned is not None:
        v = np.asarray(vel_ned, dtype=float)[:2]
        p[:2] += v * float(np.linalg.norm(v)) / (2 * cfg.brake_m_s2)
    return p


class EmergencyLanding:
    """Brake, route, descend to the chosen zone (see the module docstring).

    ``start_vel_ned``: the vehicle's velocity at ``t0_s``; the profile first brakes along it
    at ``brake_m_s2`` to :func:`stopping_point`, where ``choice.route`` must begin.
    """

    def __init__(self, choice: ZoneChoice, start_ned: np.ndarray, t0_s: float, twr: float,
                 cfg: EmergencyConfig | None = None,
                 start_vel_ned: np.ndarray | None = None) -> None:
        self.cfg = cfg or EmergencyConfig()
        self.choice = choice
        self.route = choice.route
        self.brake_from = np.asarray(start_ned, dtype=float)[:2].copy()
        v0 = np.zeros(2) if start_vel_ned is None else np.asarray(start_vel_ned, float)[:2]
        self.brake_speed = float(np.linalg.norm(v0))
        self.brake_dir = v0 / self.brake_speed if self.brake_speed > 1e-3 else np.zeros(2)
        self.t_brake = self.brake_speed / self.cfg.brake_m_s2 if self.brake_speed > 1e-3 else 0.0
        self.seg = np.linalg.norm(np.diff(self.route, axis=0), axis=1)
        self.total_m = float(self.seg.sum())
        self.z0 = float(start_ned[2])
        self.t0 = t0_s
        self.speed = cruise_speed_m_s(self.cfg, twr)
        a, v = self.cfg.accel_m_s2, self.speed
        # trapezoidal speed profile along the route
        self.t_ramp = v / a
        d_ramp = 0.5 * a * self.t_ramp**2
        if 2 * d_ramp > self.total_m:
            self.t_ramp = math.sqrt(self.total_m / a)
            self.speed = a * self.t_ramp
            d_ramp = self.total_m / 2
        cruise_m = self.total_m - 2 * d_ramp
        self.t_cruise_end = (self.t_brake + 2 * self.t_ramp
                             + (cruise_m / self.speed if cruise_m > 0 else 0.0))

    def _along(self, t: float) -> tuple[float, float]:
        """Distance along the route and speed at ``t`` s since the end of braking."""
        a, v, tr = self.cfg.accel_m_s2, self.speed, self.t_ramp
        te = self.t_cruise_end - self.t_brake
        if t <= 0:
            return 0.0, 0.0
        if t < tr:
            return 0.5 * a * t * t, a * t
        d_ramp = 0.5 * a * tr * tr
        if t < te - tr:
            return d_ramp + v * (t - tr), v
        if t < te:
            tt = te - t
            return self.total_m - 0.5 * a * tt * tt, a * tt
        return self.total_m, 0.0

    def descending(self, now_s: float) -> bool:
        """Whether the profile is past its route, in the descent over the zone."""
        return now_s - self.t0 >= self.t_cruise_end

    def target(self, now_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position target (NED) and velocity feed-forward at ``now_s``."""
        t = now_s - self.t0
        if t < self.t_brake:  # constant deceleration along the motion at t0
            a = self.cfg.brake_m_s2
            p = self.brake_from + self.brake_dir * (self.brake_speed * t - 0.5 * a * t * t)
            vel = self.brake_dir * (self.brake_speed - a * t)
            return np.array([p[0], p[1], self.z0]), np.array([vel[0], vel[1], 0.0])
        d, v = self._along(t - self.t_brake)
        if len(self.seg) == 0:  # already over the zone: a route of one point, descend there
            p, vel_ne = np.asarray(self.route[0], dtype=float), np.zeros(2)
        else:
            cum = np.concatenate([[0.0], np.cumsum(self.seg)])
            i = int(np.clip(np.searchsorted(cum, d, side="right") - 1, 0, len(self.seg) - 1))
            frac = (d - cum[i]) / self.seg[i] if self.seg[i] > 0 else 0.0
            p = self.route[i] + frac * (self.route[i + 1] - self.route[i])
            direction = (self.route[i + 1] - self.route[i]) / max(self.seg[i], 1e-9)
            vel_ne = direction * v
        if t < self.t_cruise_end:
            z, vz = self.z0, 0.0
        else:  # z(t) = z0 - v t (NED: z grows toward the ground), to below the surface
            vz = self.cfg.descent_speed_m_s
            z = min(self.z0 + vz * (t - self.t_cruise_end), 0.5)
        return np.array([p[0], p[1], z]), np.array([vel_ne[0], vel_ne[1], vz])
