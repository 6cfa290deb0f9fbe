"""The FDI and emergency-landing component of the companion (nav component 191).

Sans-I/O like every component (``step(now_s, inbox) -> outbox``): it listens to the FC's
telemetry, runs the model-based detector on every motor interval and reports
VEG_FDI_STATUS at ``status_hz`` (and at once on a change of state). On a confirmed fault:

1. STATUSTEXT CRITICAL to the GCS, naming the rotor and the estimated loss;
2. the mission is aborted (``on_fault`` callback: the executor stops streaming);
3. a loss of ``motor_loss_from`` or more (or one the channel cannot size): the FC is
   commanded into motor-loss mode (VEG_CMD_DO_MOTOR_LOSS, re-sent until acknowledged);
   a smaller one keeps four-rotor control;
4. with landing zones configured: the zone is chosen (``emergency.choose_zone``) and the
   route-then-descend profile streamed at 20 Hz until the FC disarms; without zones the FC
   descends where it is. On four rotors the route is flown in offboard mode and the descent
   handed to the FC's LAND mode (MAV_CMD_NAV_LAND, re-sent until acknowledged) once over
   the zone, as a MAVSDK app lands with ``action.land()``: the FC's touchdown detector runs
   in LAND, not in offboard, so a descent streamed to the ground never disarmed.

A second fault is reported the same way even when it is not survivable; it never moves the
FC's motor-loss mode off the rotor it already gave up.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from companion.fdi.detector import ModelFdi, ModelFdiConfig
from companion.fdi.emergency import (
    HERE,
    SIDESTEP_MAX_M,
    EmergencyConfig,
    EmergencyLanding,
    LandingZone,
    RoutePlanner,
    SpotCheck,
    ZoneChoice,
    choose_zone,
    clear_touchdown,
    reach_m,
    stopping_point,
    straight_route,
    thrust_to_weight,
)
from companion.fdi.model import RotorModel
from companion.fdi.samples import FC_COMPONENT_ID, FcSampleCollator
from companion.fdi.status import FaultReport, FdiState
from companion.link import dialect

MAV_SEVERITY_CRITICAL = 2
MAX_OBJECTS = 256  # object sightings kept before the ones past object_memory_s are dropped
POS_VEL_MASK = 0b0000_1101_1100_0000  # position + velocity, no acceleration, no yaw (free)


class FdiComponent:
    """Rotor-fault monitor and emergency landing (see the module docstring)."""

    def __init__(self, model: RotorModel, zones: Sequence[LandingZone] = (),
                 config: ModelFdiConfig | None = None,
                 emergency: EmergencyConfig | None = None,
                 planner: RoutePlanner = straight_route,
                 on_fault: Callable[[FaultReport], None] | None = None,
                 system_id: int = 1, component_id: int = 191, status_hz: float = 5.0,
                 motor_loss_from: float = 0.5,
                 zones_provider: Callable[[], Sequence[LandingZone]] | None = None,
                 spot_check: SpotCheck | None = None, object_memory_s: float = 120.0) -> None:
        self.model = model
        self.detector = ModelFdi(model, config)
        self.collator = FcSampleCollator()
        self.zones = list(zones)
        self.zones_provider = zones_provider  # asked at the fault (e.g. the rally points now)
        self.emergency_cfg = emergency or EmergencyConfig()
        self.planner = planner
        self.on_fault = on_fault
        self.system_id = system_id
        self.component_id = component_id
        self.status_hz = status_hz
        self.motor_loss_from = motor_loss_from
        self.reports: list[FaultReport] = []
        self.report_times_s: list[float] = []  # the component's clock at each confirmation
        self.landing: EmergencyLanding | None = None
        self._mav = dialect.load()
        self._next_status_s = 0.0
        self._last_state = FdiState.NOMINAL
        self._pending_cmd: tuple[int, float] | None = None  # motor, next send time
        self._ml_motor: int | None = None  # the rotor the FC's motor-loss mode gave up
        self._pending_plan: FaultReport | None = None
        self._pos: np.ndarray | None = None
        self._vel: np.ndarray | None = None
        self._next_target_s = 0.0
        self._want_offboard_s: float | None = None
        self._land_cmd_s: float | None = None  # next NAV_LAND send (None: not yet / acked)
        self._land_acked = False
        # where the camera placed objects (VEG_DETECTION): key -> (north, east, time seen)
        self.objects: dict[tuple, tuple[float, float, float]] = {}
        self.object_memory_s = object_memory_s
        self.spot_check = spot_check  # may a touchdown in place move to a candidate?

    def step(self, now_s: float, inbox: Sequence[Any]) -> list[Any]:
        """Run the detector on what the FC sent; report, command and steer."""
        out: list[Any] = []
        new: list[FaultReport] = []
        for msg in inbox:
            kind = msg.get_type()
            if kind == "VEG_DETECTION":
                self.note_detection(now_s, msg)
            if msg.get_srcComponent() != FC_COMPONENT_ID:
                continue
            if kind == "LOCAL_POSITION_NED":
                self._pos = np.array([msg.x, msg.y, msg.z])
                self._vel = np.array([msg.vx, msg.vy, msg.vz])
            elif kind == "COMMAND_ACK" and msg.command == self._mav.VEG_CMD_DO_MOTOR_LOSS:
                self._pending_cmd = None
            elif (kind == "COMMAND_ACK" and msg.command == self._mav.MAV_CMD_NAV_LAND
                  and msg.result == self._mav.MAV_RESULT_ACCEPTED):
                self._land_acked, self._land_cmd_s = True, None
            for iv in self.collator.feed(msg):
                new += self.detector.update(iv)
        for rep in new:
            out += self._on_fault(now_s, rep)
        if self._pending_plan is not None and not self.detector.refining:
            out += self._plan(now_s, self._pending_plan)
        if self._pending_cmd is not None and now_s >= self._pending_cmd[1]:
            motor = self._pending_cmd[0]
            out.append(self._mav.MAVLink_command_long_message(
                1, 1, self._mav.VEG_CMD_DO_MOTOR_LOSS, 0, motor, 0, 0, 0, 0, 0, 0))
            self._pending_cmd = (motor, now_s + 0.2)
        st = self.detector.status
        if st.state != self._last_state or now_s >= self._next_status_s:
            self._last_state = st.state
            self._next_status_s = now_s + 1.0 / self.status_hz
            out.append(st.to_mavlink(self._mav))
        if self._want_offboard_s is not None and now_s >= self._want_offboard_s:
            self._want_offboard_s = None  # four rotors left: fly the route in offboard mode
            out.append(self._mav.MAVLink_command_long_message(
                1, 1, self._mav.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
        four_rotors = self._ml_motor is None  # the route in offboard, then the FC's LAND
        if (four_rotors and not self._land_acked and self._land_cmd_s is None
                and self._want_offboard_s is None  # after the offboard switch, never before
                and self.landing is not None and self.landing.descending(now_s)):
            self._land_cmd_s = now_s  # over the zone: the FC's LAND mode takes the descent
        if self._land_cmd_s is not None and now_s >= self._land_cmd_s and self.collator.armed:
            self._land_cmd_s = now_s + 0.5
            out.append(self._mav.MAVLink_command_long_message(
                1, 1, self._mav.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0))
        if (self.landing is not None and not self._land_acked and now_s >= self._next_target_s
                and self.collator.armed):
            self._next_target_s = now_s + 0.05
            pos, vel = self.landing.target(now_s)
            out.append(self._mav.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, self._mav.MAV_FRAME_LOCAL_NED, POS_VEL_MASK, *map(float, pos),
                *map(float, vel), 0, 0, 0, 0, 0))
        return out

    def note_detection(self, now_s: float, msg: Any) -> None:
        """Keep where a VEG_DETECTION is on the ground (by track; untracked: by place). Also
        fed by step() with what its inbox holds (the vision component on the router)."""
        n, e = float(msg.x), float(msg.y)
        if not (np.isfinite(n) and np.isfinite(e)):
            return
        key = ((msg.get_srcComponent(), msg.track_id) if msg.track_id
               else ("at", round(n, 1), round(e, 1)))
        self.objects[key] = (n, e, now_s)
        if len(self.objects) > MAX_OBJECTS:  # a long flight's tracks: forget the old ones
            self.objects = {k: v for k, v in self.objects.items()
                            if now_s - v[2] <= self.object_memory_s}

    def objects_ne(self, now_s: float) -> np.ndarray:
        """(k, 2) north, east of the objects seen in the last ``object_memory_s``."""
        recent = [(n, e) for n, e, t in self.objects.values()
                  if now_s - t <= self.object_memory_s]
        return np.array(recent, dtype=float).reshape(-1, 2)

    def _clear_of_objects(self, now_s: float, choice: ZoneChoice, origin: np.ndarray,
                          twr: float) -> ZoneChoice:
        """With no zone to reach, the touchdown in place moved off the objects the camera
        saw (emergency.clear_touchdown), within what the descent allows; unchanged if it is
        clear already or no clear point is in reach."""
        objs = self.objects_ne(now_s)
        if choice.zone.name != HERE or not len(objs):
            return choice
        reach = reach_m(self.emergency_cfg, twr, -float(origin[2]), SIDESTEP_MAX_M)
        here = np.asarray(origin[:2], dtype=float)
        spot = clear_touchdown(here, objs, reach, spot_ok=self.spot_check)
        if spot is None or np.array_equal(spot, here):
            return choice
        d = float(np.linalg.norm(spot - here))
        return ZoneChoice(LandingZone(HERE, float(spot[0]), float(spot[1])),
                          np.array([here, spot]), d, d, True, choice.ranking)

    def _on_fault(self, now_s: float, rep: FaultReport) -> list[Any]:
        self.reports.append(rep)
        self.report_times_s.append(now_s)
        if self.on_fault is not None:
            self.on_fault(rep)
        text = rep.describe() if len(self.reports) == 1 else f"second fault: {rep.describe()}"
        out = [self._mav.MAVLink_statustext_message(MAV_SEVERITY_CRITICAL,
                                                   text[:50].encode(), 0, 0)]
        self._pending_plan = rep  # planned once the detector has refined its loss estimate
        return out

    def _plan(self, now_s: float, rep: FaultReport) -> list[Any]:
        self._pending_plan = None
        loss = float(self.detector.loss[rep.motor]) if rep.channel == "dynamics" \
            else rep.thrust_loss
        first = len(self.reports) == 1
        ml_mode = not (loss < self.motor_loss_from) or not first
        # The FC's motor-loss mode gives up one rotor. A second fault is reported but never
        # moves that mode to another rotor: three are then not enough whichever is dropped,
        # and switching would cut a working one (a false second report did exactly that).
        if ml_mode and (first or self._ml_motor is None):
            self._pending_cmd = (rep.motor, now_s)
            self._ml_motor = rep.motor
        twr = thrust_to_weight(self.model, rep.motor, 1.0 if ml_mode else loss)
        out: list[Any] = []
        if self.zones_provider is not None:
            self.zones = list(self.zones_provider())
        if self.zones and self._pos is not None and first:
            origin = stopping_point(self._pos, self._vel, self.emergency_cfg)
            choice = choose_zone(self.zones, origin, twr, self.emergency_cfg, self.planner)
            choice = self._clear_of_objects(now_s, choice, origin, twr)
            self.landing = EmergencyLanding(choice, self._pos, now_s, twr, self.emergency_cfg,
                                            self._vel)
            if choice.zone.name != HERE:
                what = f"landing at zone {choice.zone.name}, {choice.route_m:.1f} m"
            elif choice.route_m == 0.0:
                what = "no zone reachable, landing here"
            else:  # moved off the objects the camera saw
                what = f"no zone, landing {choice.route_m:.1f} m aside"
            out.append(self._mav.MAVLink_statustext_message(
                MAV_SEVERITY_CRITICAL, f"FDI: {loss:.0%} loss, {what}"[:50].encode(), 0, 0))
        elif not self.zones and first:
            out.append(self._mav.MAVLink_statustext_message(
                MAV_SEVERITY_CRITICAL, b"FDI: no landing zones, descending in place", 0, 0))
        if not ml_mode and self.landing is not None:
            self._want_offboard_s = now_s + 0.1  # after the first targets: the FC asks for a stream
        return out
