"""Mission upload from the ground side (``veg mission upload FILE --to CONN``).

The client half of the mission protocol over a real link: MISSION_COUNT, answer each
MISSION_REQUEST_INT with its MISSION_ITEM_INT, wait for MISSION_ACK; then the rally points.
Nothing is sent before the whole file validated.
"""

from __future__ import annotations

import time

from companion.errors import VegError
from companion.link import dialect
from companion.link.framing import Codec
from companion.link.link import MavLink
from companion.mission.convert import MISSION_TYPE_RALLY, Item, mission_items, rally_items
from companion.mission.schema import Mission

ACK_NAMES = {0: "ACCEPTED", 1: "ERROR", 2: "UNSUPPORTED_FRAME", 3: "UNSUPPORTED",
             4: "NO_SPACE", 5: "INVALID", 13: "INVALID_SEQUENCE", 15: "OPERATION_CANCELLED"}


def _upload_list(link: MavLink, items: list[Item], mission_type: int, target=(1, 1),
                 timeout_s: float = 5.0) -> None:
    mav = dialect.load()
    link.send(mav.MAVLink_mission_count_message(*target, len(items), mission_type))
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for msg in link.receive():
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and \
                    msg.mission_type == mission_type and 0 <= msg.seq < len(items):
                it = items[msg.seq]
                p = it.params
                link.send(mav.MAVLink_mission_item_int_message(
                    *target, it.seq, it.frame, it.command, int(it.seq == 0), it.autocontinue,
                    p[0], p[1], p[2], p[3], it.x, it.y, it.z, mission_type))
                deadline = time.monotonic() + timeout_s
            elif kind == "MISSION_ACK" and msg.mission_type == mission_type:
                if msg.type != 0:
                    raise VegError(f"the vehicle refused the upload: MISSION_ACK "
                                   f"{ACK_NAMES.get(msg.type, msg.type)}")
                return
            elif kind == "STATUSTEXT" and "Mission" in msg.text:
                print(f"vehicle: {msg.text}")
        time.sleep(0.005)
    raise VegError(f"no MISSION_ACK from the vehicle within {timeout_s:g} s")


def upload_exchange(exchange, items: list[Item], mission_type: int = 0,
                    target=(1, 1), max_rounds: int = 10_000) -> int:
    """The same upload handshake, driven by ``exchange(msgs) -> replies`` (in-process runs
    pack and parse every message too). Returns the MISSION_ACK result."""
    mav = dialect.load()
    replies = exchange([mav.MAVLink_mission_count_message(*target, len(items), mission_type)])
    for _ in range(max_rounds):
        nxt = []
        for msg in replies:
            kind = msg.get_type()
            if kind == "MISSION_ACK" and msg.mission_type == mission_type:
                return int(msg.type)
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and 0 <= msg.seq < len(items):
                it = items[msg.seq]
                p = it.params
                nxt.append(mav.MAVLink_mission_item_int_message(
                    *target, it.seq, it.frame, it.command, int(it.seq == 0), it.autocontinue,
                    p[0], p[1], p[2], p[3], it.x, it.y, it.z, mission_type))
        replies = exchange(nxt)
    raise VegError("mission upload did not finish")


def upload(mission: Mission, conn: str, timeout_s: float = 5.0) -> tuple[int, int]:
    """Upload the mission and its landing zones to ``conn``; return (items, rally points)."""
    link = MavLink(conn, Codec(255, 190))
    try:
        mav = dialect.load()
        link.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # let udpin peers find us
        items, rally = mission_items(mission), rally_items(mission)
        _upload_list(link, items, 0, timeout_s=timeout_s)
        if rally:
            _upload_list(link, rally, MISSION_TYPE_RALLY, timeout_s=timeout_s)
        return len(items), len(rally)
    finally:
        link.close()
