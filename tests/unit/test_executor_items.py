"""Mission executor against a point-mass stand-in for the FC: item frames (AMSL vs above the
origin), the WPL home line, waypoint hold and NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH."""

from __future__ import annotations

import math

from companion.link import dialect
from companion.link.framing import Codec, FrameScanner
from companion.mission.convert import Item, ned_to_global
from companion.mission.executor import MISSION_MODE, MissionExecutor
from companion.mission.protocol import MissionStore
from companion.mission.schema import Origin

MAV = dialect.load()
ORIGIN = Origin(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
SPEED = 2.0


class PointFC:
    """Arms, takes the mission mode, and moves toward the last target at a fixed speed."""

    def __init__(self, start=(0.5, 0.5, 0.0)):
        self.pos = list(start)
        self.armed = False
        self.mode = 0
        self.target = None
        self.targets = []
        self.commands = []
        self._codec = Codec(1, 1)

    def _as_wire(self, msg):
        return FrameScanner().feed(self._codec.pack(msg))[0]

    def telemetry(self):
        hb = MAV.MAVLink_heartbeat_message(2, 12, 128 if self.armed else 0, self.mode, 4, 3)
        lp = MAV.MAVLink_local_position_ned_message(0, *self.pos, 0, 0, 0)
        return [self._as_wire(hb), self._as_wire(lp)]

    def take(self, msgs, dt):
        for m in msgs:
            if m.get_type() == "COMMAND_LONG":
                self.commands.append(m.command)
                if m.command == 400:
                    self.armed = True
                elif m.command == 176:
                    self.mode = MISSION_MODE
            elif m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                self.target = (m.x, m.y, m.z)
                self.targets.append(self.target)
        if self.target is not None and self.mode == MISSION_MODE:
            d = [t - p for t, p in zip(self.target, self.pos, strict=True)]
            n = math.hypot(*d)
            step = min(n, SPEED * dt)
            if n > 0:
                self.pos = [p + step * c / n for p, c in zip(self.pos, d, strict=True)]


def _item(seq, command, n=0.0, e=0.0, z=0.0, frame=6, params=(0.0, 0.0, 0.0, 0.0)):
    lat, lon = ned_to_global(ORIGIN, n, e)
    return Item(seq, command, params, round(lat * 1e7), round(lon * 1e7), z, frame=frame)


def _fly(items, seconds=60.0, dt=0.05):
    store = MissionStore(mission=items)
    ex = MissionExecutor(store, ORIGIN, speed_m_s=SPEED)
    fc = PointFC()
    ex.start()
    texts = []
    t = 0.0
    while t < seconds and ex.state not in ("done", "stopped"):
        out = ex.step(t, fc.telemetry())
        texts += [m.text for m in out if m.get_type() == "STATUSTEXT"]
        fc.take(out, dt)
        t += dt
    return ex, fc, texts, t


def test_wpl_home_line_is_skipped_and_amsl_altitudes_are_converted():
    items = [
        _item(0, 16, 0.0, 0.0, 488.0, frame=0),  # the home line of a QGC WPL file (AMSL)
        _item(1, 22, z=1.2),
        _item(2, 16, 3.0, 0.0, 489.5, frame=0),  # 1.5 m above the origin, given AMSL
        _item(3, 16, 3.0, 2.0, 1.0, frame=6),  # 1 m above the origin
        _item(4, 21, 3.0, 2.0, 0.0),
    ]
    ex, fc, texts, _ = _fly(items)
    assert ex.state == "done"
    assert any("item 0 is a home line" in t for t in texts)
    assert all(-2.0 < t[2] <= 0.0 for t in fc.targets)  # never 488 m up, never underground
    assert abs(min(t[2] for t in fc.targets) + 1.5) < 0.1
    assert fc.commands[-1] == 21  # landed by NAV_LAND
    assert math.dist(fc.pos[:2], (3.0, 2.0)) < 0.1


def test_a_real_first_waypoint_above_ground_is_flown():
    items = [_item(0, 16, 1.0, 0.0, 2.0), _item(1, 21, 1.0, 0.0, 0.0)]
    ex, fc, texts, _ = _fly(items)
    assert ex.state == "done" and not any("home line" in t for t in texts)
    assert abs(min(t[2] for t in fc.targets) + 2.0) < 0.1  # climbs to the waypoint


def test_loiter_time_holds_and_return_to_launch_lands_where_it_started():
    items = [
        _item(0, 22, z=1.0),
        _item(1, 16, 4.0, 0.0, 1.0),
        _item(2, 19, z=1.0, params=(3.0, 0.0, 0.0, 0.0)),  # no position: loiter here, 3 s
        _item(3, 20),
    ]
    ex, fc, _texts, t_end = _fly(items)
    assert ex.state == "done" and ex.reached == [0, 1, 2, 3]
    assert fc.commands[-1] == 21
    assert math.dist(fc.pos[:2], (0.5, 0.5)) < 0.1  # back over the start, then NAV_LAND
    # 1 m up, 4 m out and 4 m back at 2 m/s: ~5 s of flight; the loiter adds its 3 s
    assert t_end > 7.5


def test_uploads_above_the_ceiling_or_underground_are_refused_with_the_reason():
    ex = MissionExecutor(MissionStore(), Origin(alt_m=0.0))
    wpl = [_item(0, 16, 0.0, 0.0, 488.0, frame=0), _item(1, 22, z=1.2),
           _item(2, 16, 1.0, 0.0, 1.2), _item(3, 21, 1.0, 0.0, 0.0)]
    assert ex.validate(wpl) is None  # the home line's 488 m AMSL is not a place to fly to
    high = [_item(0, 22, z=1.2), _item(1, 16, 1.0, 0.0, 488.0, frame=0)]
    assert ex.validate(high) == "item 1 at 488 m above origin, limit 0..30 m"
    ex.apply_param("EXEC_ALT_MAX_M", 500.0)
    assert ex.validate(high) is None
    low = [_item(0, 22, z=1.2), _item(1, 16, 1.0, 0.0, -3.0)]
    assert "item 1 at -3 m" in ex.validate(low)


def _walled_navigator():
    import numpy as np

    from companion.mapping.grid import GridSpec, OccupancyGrid
    from companion.mapping.navigator import Navigator

    nav = Navigator(OccupancyGrid(GridSpec(origin_ne=(-1.0, -1.0), size_m=(8.0, 8.0))),
                    require_seen=False)
    f = np.linspace(0, 1, 80)
    wall = np.stack([np.full(80, 2.5), -1.0 + 5.0 * f, np.full(80, -1.0)], axis=1)  # n = 2.5
    nav.update_map(wall, (0.5, 0.5, -1.0))
    return nav


def test_with_a_navigator_waypoints_are_flown_around_walls():
    nav = _walled_navigator()
    items = [_item(0, 22, z=1.0), _item(1, 16, 5.0, 0.5, 1.0), _item(2, 21, 5.0, 0.5, 0.0)]
    store = MissionStore(mission=items)
    ex = MissionExecutor(store, ORIGIN, speed_m_s=SPEED, navigator=nav)
    assert ex.validate(items) is None
    fc = PointFC()
    ex.start()
    t = 0.0
    while t < 60 and ex.state not in ("done", "stopped"):
        out = ex.step(t, fc.telemetry())
        fc.take(out, 0.05)
        t += 0.05
    assert ex.state == "done", ex.reason
    blocked = nav.grid.blocked(0.2)
    for n, e, _ in fc.targets:
        assert not blocked[nav.grid.cell(n, e)]
    assert max(e for _, e, _ in fc.targets) > 4.0  # went round the end of the wall


def test_with_a_navigator_uploads_into_walls_or_unreachable_are_refused():
    nav = _walled_navigator()
    ex = MissionExecutor(MissionStore(), ORIGIN, navigator=nav)
    inside = [_item(0, 22, z=1.0), _item(1, 16, 2.5, 1.0, 1.0)]
    assert ex.validate(inside) == "item 1: (2.50, 1.00) is within 0.35 m of an obstacle"
    outside = [_item(0, 22, z=1.0), _item(1, 16, 2.0, 1.0, 1.0), _item(2, 16, 20.0, 1.0, 1.0)]
    assert "item 2: goal (20.00, 1.00) is outside the map" in ex.validate(outside)
