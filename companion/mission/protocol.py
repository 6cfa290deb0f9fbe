"""The MAVLink mission protocol, served by the companion in the autopilot's name.

The Nano cannot hold a mission, so the companion answers the mission microservice
(https://mavlink.io/en/services/mission.html) for the vehicle: upload (MISSION_COUNT ->
MISSION_REQUEST_INT ... -> MISSION_ACK), download (MISSION_REQUEST_LIST -> MISSION_COUNT ->
MISSION_ITEM_INT ...), MISSION_CLEAR_ALL, MISSION_SET_CURRENT, for the mission and rally
(landing zone) types. Ground stations and MAVSDK address these to the autopilot component,
so this component speaks with the autopilot's ids (the router diverts those messages here);
the FC itself never sees them. Sans-I/O: ``step(now_s, inbox) -> outbox``; a stalled upload
is re-requested every 0.5 s, three times, then cancelled.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from companion.link import dialect
from companion.mission.convert import (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RALLY_POINT,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    Item,
)

RETRY_S = 0.5
RETRIES = 3
MAX_ITEMS = 500
SUPPORTED = {
    MISSION_TYPE_MISSION: {MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND,
                           20,  # NAV_RETURN_TO_LAUNCH
                           19,  # NAV_LOITER_TIME
                           178},  # DO_CHANGE_SPEED
    MISSION_TYPE_RALLY: {MAV_CMD_NAV_RALLY_POINT},
}
NAV_COMMANDS = {MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND, 19,
                MAV_CMD_NAV_RALLY_POINT}
# Positions come in the global frames only (as in PX4's missions): GLOBAL(_INT) altitudes are
# AMSL, GLOBAL_RELATIVE_ALT(_INT) altitudes are above the origin. MAV_FRAME_MISSION (2) is for
# items without a position.
NAV_FRAMES = {0, 3, 5, 6}
FRAMES = NAV_FRAMES | {2}

#: Mission message types the router must hand to this component rather than to the FC.
MESSAGE_TYPES = ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
                 "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_CLEAR_ALL",
                 "MISSION_SET_CURRENT")


@dataclass
class _Upload:
    peer: tuple[int, int]
    mission_type: int
    count: int
    items: list[Item | None]
    next_seq: int = 0
    last_s: float = 0.0
    retries: int = 0


@dataclass
class MissionStore:
    """What the vehicle holds: the mission and the rally points, and the current item."""

    mission: list[Item] = field(default_factory=list)
    rally: list[Item] = field(default_factory=list)
    current: int = 0

    def items(self, mission_type: int) -> list[Item]:
        """The list for a mission type."""
        return self.rally if mission_type == MISSION_TYPE_RALLY else self.mission


class MissionServer:
    """Sans-I/O mission protocol server.

    Parameters
    ----------
    system_id, component_id
        The ids it answers with (the autopilot's).
    validate
        Optional check of a complete upload: returns None, or a reason to refuse it
        (MAV_MISSION_INVALID with a STATUSTEXT naming the reason).
    """

    def __init__(self, system_id: int = 1, component_id: int = 1,
                 validate: Callable[[list[Item], int], str | None] | None = None) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.store = MissionStore()
        self.validate = validate
        self.upload: _Upload | None = None
        self._download_type: int | None = None
        self._mav = dialect.load()
        self._next_current_s = 0.0
        self.on_change: Callable[[MissionStore], None] | None = None

    # ---- helpers ----
    def _for_me(self, msg: Any) -> bool:
        return (getattr(msg, "target_system", self.system_id) in (0, self.system_id) and
                getattr(msg, "target_component", self.component_id) in (0, self.component_id))

    def _ack(self, peer: tuple[int, int], result: int, mission_type: int) -> Any:
        return self._mav.MAVLink_mission_ack_message(peer[0], peer[1], result, mission_type)

    def _item_msg(self, peer: tuple[int, int], it: Item, current: int) -> Any:
        p = it.params
        return self._mav.MAVLink_mission_item_int_message(
            peer[0], peer[1], it.seq, it.frame, it.command, int(it.seq == current),
            it.autocontinue, p[0], p[1], p[2], p[3], it.x, it.y, it.z, it.mission_type)

    def _request(self, up: _Upload, now_s: float) -> Any:
        up.last_s = now_s
        return self._mav.MAVLink_mission_request_int_message(
            up.peer[0], up.peer[1], up.next_seq, up.mission_type)

    # ---- the protocol ----
    def step(self, now_s: float, inbox: Sequence[Any]) -> list[Any]:
        """Handle mission messages; re-request a stalled upload; MISSION_CURRENT at 1 Hz."""
        mav = self._mav
        out: list[Any] = []
        for msg in inbox:
            kind = msg.get_type()
            if kind not in MESSAGE_TYPES or not self._for_me(msg):
                continue
            peer = (msg.get_srcSystem(), msg.get_srcComponent())
            mtype = getattr(msg, "mission_type", MISSION_TYPE_MISSION)
            if kind == "MISSION_COUNT":
                if mtype not in SUPPORTED:
                    out.append(self._ack(peer, mav.MAV_MISSION_UNSUPPORTED, mtype))
                elif msg.count > MAX_ITEMS:
                    out.append(self._ack(peer, mav.MAV_MISSION_NO_SPACE, mtype))
                elif msg.count == 0:
                    self.store.items(mtype).clear()
                    self._changed()
                    out.append(self._ack(peer, mav.MAV_MISSION_ACCEPTED, mtype))
                else:
                    self.upload = _Upload(peer, mtype, msg.count, [None] * msg.count)
                    out.append(self._request(self.upload, now_s))
            elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                out += self._on_item(msg, peer, mtype, now_s)
            elif kind == "MISSION_REQUEST_LIST":
                if mtype not in SUPPORTED:
                    out.append(self._ack(peer, mav.MAV_MISSION_UNSUPPORTED, mtype))
                    continue
                self._download_type = mtype
                out.append(mav.MAVLink_mission_count_message(
                    peer[0], peer[1], len(self.store.items(mtype)), mtype))
            elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                items = self.store.items(mtype)
                if 0 <= msg.seq < len(items):
                    out.append(self._item_msg(peer, items[msg.seq], self.store.current))
                else:
                    out.append(self._ack(peer, mav.MAV_MISSION_INVALID_SEQUENCE, mtype))
            elif kind == "MISSION_CLEAR_ALL":
                if mtype == 255:  # MAV_MISSION_TYPE_ALL
                    self.store.mission.clear()
                    self.store.rally.clear()
                elif mtype in SUPPORTED:
                    self.store.items(mtype).clear()
                else:
                    out.append(self._ack(peer, mav.MAV_MISSION_UNSUPPORTED, mtype))
                    continue
                self.store.current = 0
                self._changed()
                out.append(self._ack(peer, mav.MAV_MISSION_ACCEPTED, mtype))
            elif kind == "MISSION_SET_CURRENT":
                if 0 <= msg.seq < len(self.store.mission):
                    self.store.current = msg.seq
                    self._changed()
                    out.append(self._current_msg())
                else:
                    out.append(mav.MAVLink_statustext_message(
                        mav.MAV_SEVERITY_WARNING, f"Mission: no item {msg.seq}".encode(), 0, 0))
            # MISSION_ACK from the GCS ends a download: nothing to send
        out += self._retry(now_s)
        if now_s >= self._next_current_s:
            self._next_current_s = now_s + 1.0
            out.append(self._current_msg())
        return out

    def _current_msg(self) -> Any:
        n = len(self.store.mission)
        return self._mav.MAVLink_mission_current_message(
            min(self.store.current, max(n - 1, 0)), n, 0, 0)

    def _on_item(self, msg: Any, peer: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        mav = self._mav
        up = self.upload
        if up is None or up.peer != peer or up.mission_type != mtype:
            return [self._ack(peer, mav.MAV_MISSION_OPERATION_CANCELLED, mtype)]
        if msg.seq != up.next_seq:  # out of order: ask again for the one we need
            return [self._request(up, now_s)]
        if msg.command not in SUPPORTED[mtype]:
            self.upload = None
            return [self._ack(peer, mav.MAV_MISSION_UNSUPPORTED, mtype),
                    mav.MAVLink_statustext_message(
                        mav.MAV_SEVERITY_WARNING,
                        f"Mission item {msg.seq}: command {msg.command} unsupported".encode(),
                        0, 0)]
        if msg.frame not in (NAV_FRAMES if msg.command in NAV_COMMANDS else FRAMES):
            self.upload = None
            return [self._ack(peer, mav.MAV_MISSION_UNSUPPORTED_FRAME, mtype)]
        # NaN params mean "default" (MAVLink spec; MAVSDK sends them); a position must be real
        if msg.command in NAV_COMMANDS and not math.isfinite(msg.z):
            self.upload = None
            return [self._ack(peer, mav.MAV_MISSION_INVALID, mtype)]
        x, y = (msg.x, msg.y) if msg.get_type() == "MISSION_ITEM_INT" else (
            round(msg.x * 1e7), round(msg.y * 1e7))
        up.items[msg.seq] = Item(msg.seq, msg.command,
                                 (msg.param1, msg.param2, msg.param3, msg.param4), int(x),
                                 int(y), float(msg.z), mtype, msg.frame, msg.autocontinue)
        up.next_seq += 1
        up.retries = 0
        if up.next_seq < up.count:
            return [self._request(up, now_s)]
        items = [it for it in up.items if it is not None]
        self.upload = None
        reason = self.validate(items, mtype) if self.validate else None
        if reason:
            return [self._ack(peer, mav.MAV_MISSION_INVALID, mtype),
                    mav.MAVLink_statustext_message(mav.MAV_SEVERITY_WARNING,
                                                   f"Mission refused: {reason}"[:50].encode(),
                                                   0, 0)]
        self.store.items(mtype)[:] = items  # only a whole, valid mission replaces the old one
        if mtype == MISSION_TYPE_MISSION:
            self.store.current = 0
        self._changed()
        return [self._ack(peer, mav.MAV_MISSION_ACCEPTED, mtype)]

    def _retry(self, now_s: float) -> list[Any]:
        up = self.upload
        if up is None or now_s - up.last_s < RETRY_S:
            return []
        if up.retries >= RETRIES:
            self.upload = None
            return [self._ack(up.peer, self._mav.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)]
        up.retries += 1
        return [self._request(up, now_s)]

    def _changed(self) -> None:
        if self.on_change is not None:
            self.on_change(self.store)
