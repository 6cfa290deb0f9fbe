"""Mission executor: flies the stored mission through the FC's offboard interface.

Sans-I/O component (nav/mission, comp 191). Started by MAV_CMD_MISSION_START (or
:meth:`start`); then: arm if needed, stream a hold target, switch the FC to AUTO.MISSION
(PX4 encoding), take off, go to each waypoint along a straight line at the mission speed
(position targets with velocity feed-forward, SET_POSITION_TARGET_LOCAL_NED at 20 Hz), hold
where asked (a waypoint's hold time, NAV_LOITER_TIME), return to where the mission started
and land (NAV_RETURN_TO_LAUNCH), and land with MAV_CMD_NAV_LAND at the landing item.
Altitudes follow the item's frame: AMSL for GLOBAL(_INT), above the origin for
GLOBAL_RELATIVE_ALT(_INT). An item 0 that is a waypoint in an AMSL frame ahead of the
takeoff is the home line of the QGC WPL format (ArduPilot's item 0, which MAVProxy's
``wp load`` sends): it is skipped with a STATUSTEXT, never flown. Uploads whose positions lie
above EXEC_ALT_MAX_M (or below the origin) are refused with the reason. Progress goes out as
MISSION_CURRENT, MISSION_ITEM_REACHED and STATUSTEXT. When the FC leaves the mission on its
own (a failsafe: hold, land, motor loss) the executor stops streaming and says why.
With a navigator (companion.mapping.navigator) every horizontal move goes through the
planner on the occupancy grid (replanned at 1 Hz and when the map blocks the path), and
uploads are checked against the map (a position inside an obstacle or unreachable from the
item before is refused with the reason); without one, waypoints go straight.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from companion.link import dialect
from companion.mission.convert import (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    Item,
    global_to_ned,
)
from companion.mission.protocol import MissionStore
from companion.mission.schema import Origin

TARGET_HZ = 20.0
REACHED_M = 0.2
OVER_ZONE_M = 0.06  # settle this close over a landing zone before descending
MISSION_MODE = (4 << 16) | (4 << 24)  # PX4 AUTO.MISSION
MODE_MASK = 0xFFFF0000
MAV_CMD_MISSION_START = 300
MAV_CMD_NAV_LOITER_TIME = 19
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
AMSL_FRAMES = (0, 5)  # MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT
ALT_MAX_M = 30.0  # default ceiling above the origin for uploaded positions
POSITION_COMMANDS = (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_LOITER_TIME)


def is_home_line(items: Sequence[Item], index: int) -> bool:
    """Is ``items[index]`` the home line of the WPL/ArduPilot convention?

    That is item 0, a NAV_WAYPOINT with an AMSL altitude, followed by a NAV_TAKEOFF with no
    other waypoint in between; ArduPilot never flies its item 0 either.
    """
    if index != 0 or not items:
        return False
    it = items[0]
    later = [x.command for x in items[1:]]
    if it.command != MAV_CMD_NAV_WAYPOINT or it.frame not in AMSL_FRAMES \
            or MAV_CMD_NAV_TAKEOFF not in later:
        return False
    return MAV_CMD_NAV_WAYPOINT not in later[: later.index(MAV_CMD_NAV_TAKEOFF)]
POS_VEL_YAW_MASK = 0b0000_1001_1100_0000  # use position, velocity, yaw
POS_VEL_ACC_YAW_MASK = 0b0000_1000_0000_0000  # and acceleration feed-forward
YAW_RATE_MAX = math.radians(90.0)  # heading slew toward the direction of travel
HEADING_MIN_SPEED = 0.1  # below this the heading is held
TURN_FIRST_RAD = math.radians(30.0)  # a planned leg this far off the heading: turn, then go
ALIGNED_RAD = math.radians(8.0)


class MissionExecutor:
    """Runs the mission in ``store`` on the FC (system 1, component 1)."""

    def __init__(self, store: MissionStore, origin: Origin, speed_m_s: float = 0.8,
                 system_id: int = 1, component_id: int = 191, navigator=None) -> None:
        self.store = store
        self.origin = origin
        self.speed = speed_m_s
        self.system_id = system_id
        self.component_id = component_id
        self.state = "idle"
        self.reason = ""
        self.pos = None  # FC's LOCAL_POSITION_NED
        self.armed = False
        self.custom_mode = 0
        self.index = 0
        self._seg_start = None
        self._seg_t0 = 0.0
        self._hold_until = None
        self._land_alt = 0.0
        self._next_target_s = 0.0
        self._sent_cmd_s = -1.0
        self.home = None  # where the mission started (NED): the return point
        self.navigator = navigator  # companion.mapping.navigator.Navigator, or None
        self.yaw = None  # heading setpoint: along the direction of travel (PX4's default),
        # so that the forward camera sees where the vehicle goes
        self._nav_goal = None
        self._aligning = False
        self._turning = False
        self._snapped_goal = None  # where the navigator ends the leg (a goal moved off a wall)
        self.alt_max_m = ALT_MAX_M
        self._mav = dialect.load()
        self.reached: list[int] = []
        self.reached_m = REACHED_M
        self.target_hz = TARGET_HZ

    def abort(self, reason: str) -> None:
        """Stop the mission now (an emergency took over): no more targets from here."""
        if self.state not in ("idle", "done"):
            self.state = "stopped"
            self.reason = reason

    def apply_param(self, name: str, value: float) -> None:
        """Companion parameters (companion.params) that tune the executor."""
        if name == "EXEC_SPEED" and value > 0:
            self.speed = value
        elif name == "EXEC_REACHED_M":
            self.reached_m = value
        elif name == "EXEC_TARGET_HZ":
            self.target_hz = value
        elif name == "EXEC_ALT_MAX_M":
            self.alt_max_m = value

    def validate(self, items: list[Item], mission_type: int = 0) -> str | None:
        """Why an uploaded mission cannot be flown (None: it can); the mission server's check."""
        if mission_type != 0:
            return None
        prev = self.pos[:2] if self.pos is not None else None
        for i, it in enumerate(items):
            if it.command not in POSITION_COMMANDS or is_home_line(items, i):
                continue
            n, e, d = self._item_ned(it)
            if not -0.5 <= -d <= self.alt_max_m:
                return (f"item {it.seq} at {-d:.0f} m above origin, "
                        f"limit 0..{self.alt_max_m:g} m")
            if self.navigator is None or it.command == MAV_CMD_NAV_TAKEOFF:
                continue
            if it.command == MAV_CMD_NAV_LOITER_TIME and it.x == 0 and it.y == 0:
                continue  # loiter where the vehicle is
            why = (self.navigator.why_not_free(n, e) if prev is None
                   else self.navigator.reachable(prev, (n, e)))
            if why:
                return f"item {it.seq}: {why}"
            prev = (n, e)
        return None

    # ---- control ----
    def start(self) -> None:
        """Begin the mission from item 0 (or the current item)."""
        if not self.store.mission:
            self.state, self.reason = "idle", "no mission"
            return
        self.index = self.store.current
        self.state = "arming"
        self.reason = ""

    def _item_ned(self, it: Item) -> tuple[float, float, float]:
        n, e = global_to_ned(self.origin, it.x / 1e7, it.y / 1e7)
        above_origin_m = it.z - self.origin.alt_m if it.frame in AMSL_FRAMES else it.z
        return n, e, -above_origin_m

    def _cmd(self, command: int, *params: float) -> Any:
        p = list(params) + [0.0] * (7 - len(params))
        return self._mav.MAVLink_command_long_message(1, 1, command, 0, *p)

    def _target(self, n, e, d, vel=(0.0, 0.0, 0.0), yaw=None, acc=None) -> Any:
        if yaw is None:
            yaw = self.yaw or 0.0
        mask = POS_VEL_YAW_MASK if acc is None else POS_VEL_ACC_YAW_MASK
        return self._mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, self._mav.MAV_FRAME_LOCAL_NED, mask, n, e, d, *vel, *(acc or (0, 0, 0)),
            yaw, 0)

    def _text(self, text: str, severity: int = 6) -> Any:
        return self._mav.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0)

    # ---- the step ----
    def step(self, now_s: float, inbox: Sequence[Any]) -> list[Any]:
        """Follow the FC's telemetry, advance the mission, stream targets."""
        out: list[Any] = []
        for msg in inbox:
            kind = msg.get_type()
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            if kind == "LOCAL_POSITION_NED" and src == (1, 1):
                self.pos = (msg.x, msg.y, msg.z)
            elif kind == "ATTITUDE" and src == (1, 1) and self.yaw is None:
                self.yaw = msg.yaw
            elif kind == "HEARTBEAT" and src == (1, 1):
                self.armed = bool(msg.base_mode & 128)
                self.custom_mode = msg.custom_mode
            elif kind == "COMMAND_LONG" and msg.command == MAV_CMD_MISSION_START and \
                    msg.target_component in (0, self.component_id):
                self.start()
                out.append(self._mav.MAVLink_command_ack_message(
                    msg.command, 0 if self.state != "idle" else 4, 0, 0, *src))
        if self.state in ("idle", "done", "stopped") or self.pos is None:
            return out
        items = self.store.mission
        if self.state == "arming":
            if self.armed:
                self.state = "hold"
                self.home = self.pos
            elif now_s - self._sent_cmd_s > 0.5:
                self._sent_cmd_s = now_s
                out.append(self._cmd(400, 1))
        if self.state == "hold":  # a live target stream before asking for the mission mode
            out.append(self._target(*self.pos))
            if (self.custom_mode & MODE_MASK) == MISSION_MODE:
                self.state = "fly"
                self._begin_segment(now_s)
                out.append(self._text(f"Mission: started at item {self.index}"))
            elif now_s - self._sent_cmd_s > 0.3:
                self._sent_cmd_s = now_s
                out.append(self._cmd(176, 1, 4, 4))  # DO_SET_MODE AUTO.MISSION
            return out
        if self.state == "fly":
            if (self.custom_mode & MODE_MASK) != MISSION_MODE:
                self.state = "stopped"
                self.reason = f"FC left the mission (custom_mode 0x{self.custom_mode:08x})"
                out.append(self._text("Mission: stopped, FC left mission mode", 4))
                return out
            out += self._fly(now_s, items)
        return out

    def _begin_segment(self, now_s: float) -> None:
        self._seg_start = self.pos
        self._seg_t0 = now_s
        self._hold_until = None
        self._nav_goal = None
        self._snapped_goal = None

    def _fly(self, now_s: float, items: list[Item]) -> list[Any]:
        out: list[Any] = []
        if self.index >= len(items):
            self.state = "done"
            return [self._text("Mission: complete")]
        it = items[self.index]
        if is_home_line(items, self.index):
            return [*self._reached(now_s),
                    self._text(f"Mission: item {it.seq} is a home line, skipped")]
        if it.command in (MAV_CMD_NAV_LAND, MAV_CMD_NAV_RETURN_TO_LAUNCH):
            if it.command == MAV_CMD_NAV_LAND:
                n, e, _ = self._item_ned(it)
            else:  # PX4's RTL: back over where the mission started, at this altitude, land
                n, e = (self.home or self.pos)[:2]
            if self._hold_until is None:  # the zone's altitude is the one we fly at
                self._land_alt = self.pos[2]
                self._hold_until = now_s
            over = self._snapped_goal[:2] if self._snapped_goal is not None else (n, e)
            if math.hypot(self.pos[0] - over[0], self.pos[1] - over[1]) > OVER_ZONE_M:
                # over the zone first (or the free spot the navigator moved it to)
                return self._stream_to(now_s, (n, e, self._land_alt))
            out.append(self._cmd(21))  # NAV_LAND: the FC descends and disarms
            out += self._reached(now_s)
            self.state = "done"
            return [*out, self._text("Mission: landing")]
        if it.command == MAV_CMD_NAV_TAKEOFF:
            goal = (self._seg_start[0], self._seg_start[1], -it.z)
        elif it.command in (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_TIME):
            goal = self._item_ned(it)
            if it.command == MAV_CMD_NAV_LOITER_TIME and it.x == 0 and it.y == 0:
                goal = (*self._seg_start[:2], goal[2])  # no position given: loiter here
        else:  # items the executor does not fly (e.g. DO_CHANGE_SPEED) are skipped
            return self._reached(now_s)
        out += self._stream_to(now_s, goal)
        if self._snapped_goal is not None:
            goal = self._snapped_goal
        if math.dist(self.pos, goal) < self.reached_m:
            hold = it.params[0] if it.command in (MAV_CMD_NAV_WAYPOINT,
                                                  MAV_CMD_NAV_LOITER_TIME) else 0.0
            if self._hold_until is None:
                self._hold_until = now_s + hold
            if now_s >= self._hold_until:
                out += self._reached(now_s)
        return out

    def _reached(self, now_s: float) -> list[Any]:
        mav = self._mav
        self.reached.append(self.index)
        out = [mav.MAVLink_mission_item_reached_message(self.index)]
        self.index += 1
        self.store.current = min(self.index, max(len(self.store.mission) - 1, 0))
        out.append(mav.MAVLink_mission_current_message(self.store.current,
                                                       len(self.store.mission), 0, 0))
        self._begin_segment(now_s)
        return out

    def _stream_to(self, now_s: float, goal: tuple[float, float, float]) -> list[Any]:
        """A point moving from the segment start toward ``goal`` at the mission speed
        (along the planned path when there is a navigator and the move is horizontal)."""
        start = self._seg_start or self.pos
        if self.navigator is not None and math.dist(start[:2], goal[:2]) > self.reached_m:
            return self._stream_planned(now_s, goal)
        if now_s < self._next_target_s:
            return []
        self._next_target_s = now_s + 1.0 / self.target_hz
        start = self._seg_start or self.pos
        length = math.dist(start, goal)
        if length < 1e-6:
            return [self._target(*goal)]
        s = min(self.speed * (now_s - self._seg_t0), length)
        f = s / length
        point = tuple(a + f * (b - a) for a, b in zip(start, goal, strict=True))
        vel = tuple(self.speed * (b - a) / length for a, b in zip(start, goal, strict=True))
        if s >= length:
            vel = (0.0, 0.0, 0.0)
        return [self._target(*point, vel=vel, yaw=self._heading(vel))]

    def _heading(self, vel, hint: float | None = None) -> float:
        """Slew the heading setpoint toward ``hint`` (the navigator's look-ahead direction)
        or else the horizontal direction of ``vel``."""
        yaw = self.yaw or 0.0
        want = hint
        if want is None and math.hypot(vel[0], vel[1]) > HEADING_MIN_SPEED:
            want = math.atan2(vel[1], vel[0])
        if want is not None:
            err = math.remainder(want - yaw, 2 * math.pi)
            step = YAW_RATE_MAX / self.target_hz
            yaw = math.remainder(yaw + max(-step, min(step, err)), 2 * math.pi)
        self.yaw = yaw
        return yaw

    def _stream_planned(self, now_s: float, goal: tuple[float, float, float]) -> list[Any]:
        """Follow the navigator's trajectory; first turn to face the leg when it starts far
        off the heading, so that the forward camera has seen the way before the vehicle
        moves along it (the plan is made again once facing it, on the fresher map)."""
        nav = self.navigator
        if self._nav_goal != goal:
            self._nav_goal = goal
            self._aligning = True
        if self._aligning:
            nav.v_max = self.speed
            if not nav.plan(now_s, self.pos, goal):
                return self._unreachable(nav.reason)
            pts = nav.leg.traj.points
            yaw = self.yaw or 0.0
            want = math.atan2(pts[1][1] - pts[0][1], pts[1][0] - pts[0][0]) \
                if len(pts) > 1 else yaw
            err = math.remainder(want - yaw, 2 * math.pi)
            if abs(err) > (ALIGNED_RAD if self._turning else TURN_FIRST_RAD):
                self._turning = True
                if now_s < self._next_target_s:
                    return []
                self._next_target_s = now_s + 1.0 / self.target_hz
                self._heading((0.0, 0.0, 0.0), want)  # one slew step toward the leg
                return [self._target(*self._seg_start)]  # hold while turning
            self._aligning = self._turning = False
        self._snapped_goal = nav.leg.goal if nav.leg is not None else None
        if now_s < self._next_target_s:
            return []
        self._next_target_s = now_s + 1.0 / self.target_hz
        sp = nav.setpoint(now_s)
        if sp is None:  # the map closed the way and no other path exists
            return self._unreachable(nav.reason)
        return [self._target(*sp[0], vel=sp[1], yaw=self._heading(sp[1], nav.heading_hint),
                             acc=nav.acc_ff)]

    def _unreachable(self, why: str) -> list[Any]:
        seq = self.store.mission[self.index].seq if self.index < len(self.store.mission) else -1
        self.state, self.reason = "stopped", f"item {seq} unreachable: {why}"
        return [self._target(*self.pos), self._text(f"Mission: item {seq} unreachable", 4),
                self._text(why[:50], 4)]


def is_mission_start(msg: Any) -> bool:
    """A ground station asking the autopilot (1, 1) to start the mission: DO_SET_MODE to PX4's
    AUTO.MISSION (what MAVSDK's start_mission, QGroundControl and pymavlink's ``set_mode``
    send), MISSION_START, or the legacy SET_MODE message with AUTO.MISSION's custom mode."""
    kind = msg.get_type()
    if kind == "SET_MODE":
        # SET_MODE has no component field: it addresses the whole system.
        return msg.target_system == 1 and (msg.custom_mode & MODE_MASK) == MISSION_MODE
    if kind != "COMMAND_LONG" or msg.target_system != 1 or \
            msg.target_component not in (0, 1):
        return False
    if msg.command == MAV_CMD_MISSION_START:
        return True
    return msg.command == 176 and int(msg.param2) == 4 and int(msg.param3) == 4


class MissionStartProxy:
    """Answers mission-start requests in the autopilot's name (ids 1, 1).

    The FC only enters AUTO.MISSION once a target stream is running, which the executor
    provides; so the request is routed here, the executor starts, and the COMMAND_ACK goes
    back to the requester once the FC reports the mission mode (or a refusal after 3 s).
    """

    def __init__(self, executor: MissionExecutor, system_id: int = 1, component_id: int = 1):
        self.executor = executor
        self.system_id = system_id
        self.component_id = component_id
        self._pending: list[tuple[int, tuple[int, int], float]] = []
        self._mav = dialect.load()

    def step(self, now_s: float, inbox: Sequence[Any]) -> list[Any]:
        """Start the executor on a request; ack when the FC is in the mission mode."""
        out = []
        for msg in inbox:
            if is_mission_start(msg):
                self.executor.start()
                if msg.get_type() == "SET_MODE":
                    continue  # SET_MODE has no acknowledgement; HEARTBEAT shows the mode
                requester = (msg.get_srcSystem(), msg.get_srcComponent())
                if self.executor.state == "idle":  # nothing to fly
                    out.append(self._mav.MAVLink_command_ack_message(msg.command, 4, 0, 0,
                                                                     *requester))
                else:
                    self._pending.append((msg.command, requester, now_s))
        keep = []
        for command, requester, t0 in self._pending:
            if self.executor.state == "fly":
                out.append(self._mav.MAVLink_command_ack_message(command, 0, 0, 0, *requester))
            elif now_s - t0 > 3.0 or self.executor.state in ("stopped", "idle"):
                out.append(self._mav.MAVLink_command_ack_message(command, 4, 0, 0, *requester))
            else:
                keep.append((command, requester, t0))
        self._pending = keep
        return out
