"""Mission protocol server, driven with hand-made messages through pack/parse."""

from __future__ import annotations

from companion.link.framing import Codec, FrameScanner
from companion.mission.convert import mission_items, rally_items
from companion.mission.protocol import MissionServer
from companion.mission.schema import parse_mission

MISSION = """name: t
waypoints:
  - {n: 1.0, e: 2.0, d: -1.5}
  - {n: 5.0, e: -3.0, d: -2.0, hold_s: 3}
landing_zones:
  - {name: a, n: 0.0, e: 0.0}
"""


class Gcs:
    """A ground station talking to the server through real MAVLink frames."""

    def __init__(self, server):
        self.server = server
        self.codec = Codec(255, 190)
        self.scan = FrameScanner()
        self.srv_codec = Codec(1, 1)
        self.t = 0.0

    def exchange(self, msgs, dt=0.01):
        self.t += dt
        inbox = self.scan.feed(b"".join(self.codec.pack(m) for m in msgs))
        out = self.server.step(self.t, inbox)
        return self.scan.feed(b"".join(self.srv_codec.pack(m) for m in out))


def _of(msgs, kind):
    return [m for m in msgs if m.get_type() == kind]


def _upload(gcs, mav, items, mtype=0):
    replies = gcs.exchange([mav.MAVLink_mission_count_message(1, 1, len(items), mtype)])
    for it in items:
        (req,) = _of(replies, "MISSION_REQUEST_INT")
        assert req.seq == it.seq
        p = it.params
        replies = gcs.exchange([mav.MAVLink_mission_item_int_message(
            1, 1, it.seq, it.frame, it.command, 0, 1, p[0], p[1], p[2], p[3], it.x, it.y, it.z,
            mtype)])
    return _of(replies, "MISSION_ACK")


def test_upload_then_download_gives_back_the_same_items(mav):
    server = MissionServer()
    gcs = Gcs(server)
    items = mission_items(parse_mission(MISSION))
    (ack,) = _upload(gcs, mav, items)
    assert ack.type == mav.MAV_MISSION_ACCEPTED and len(server.store.mission) == 4
    (count,) = _of(gcs.exchange([mav.MAVLink_mission_request_list_message(1, 1, 0)]),
                   "MISSION_COUNT")
    assert count.count == 4
    got = []
    for seq in range(4):
        (it,) = _of(gcs.exchange([mav.MAVLink_mission_request_int_message(1, 1, seq, 0)]),
                    "MISSION_ITEM_INT")
        got.append((it.seq, it.command, it.x, it.y, round(it.z, 3)))
    assert got == [(i.seq, i.command, i.x, i.y, round(i.z, 3)) for i in items]


def test_rally_points_are_a_separate_list(mav):
    server = MissionServer()
    gcs = Gcs(server)
    m = parse_mission(MISSION)
    (ack,) = _upload(gcs, mav, rally_items(m), mtype=2)
    assert ack.type == 0 and len(server.store.rally) == 1 and not server.store.mission


def test_error_codes(mav):
    server = MissionServer()
    gcs = Gcs(server)
    (ack,) = _of(gcs.exchange([mav.MAVLink_mission_count_message(1, 1, 3, 1)]), "MISSION_ACK")
    assert ack.type == mav.MAV_MISSION_UNSUPPORTED  # fences are not supported
    (ack,) = _of(gcs.exchange([mav.MAVLink_mission_count_message(1, 1, 60000, 0)]),
                 "MISSION_ACK")
    assert ack.type == mav.MAV_MISSION_NO_SPACE
    # an unsupported command mid-upload refuses the whole mission; the old one stays
    items = mission_items(parse_mission(MISSION))
    _upload(gcs, mav, items)
    gcs.exchange([mav.MAVLink_mission_count_message(1, 1, 2, 0)])
    replies = gcs.exchange([mav.MAVLink_mission_item_int_message(
        1, 1, 0, 6, 31337, 0, 1, 0, 0, 0, 0, 0, 0, 1, 0)])
    (ack,) = _of(replies, "MISSION_ACK")
    assert ack.type == mav.MAV_MISSION_UNSUPPORTED and len(server.store.mission) == 4
    # an item without a running upload
    (ack,) = _of(gcs.exchange([mav.MAVLink_mission_item_int_message(
        1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 0, 0, 1, 0)]), "MISSION_ACK")
    assert ack.type == mav.MAV_MISSION_OPERATION_CANCELLED
    # download of an index that does not exist
    (ack,) = _of(gcs.exchange([mav.MAVLink_mission_request_int_message(1, 1, 9, 0)]),
                 "MISSION_ACK")
    assert ack.type == mav.MAV_MISSION_INVALID_SEQUENCE


def test_validation_refuses_with_a_reason(mav):
    server = MissionServer(validate=lambda items, t: "waypoint 1 inside a wall")
    gcs = Gcs(server)
    acks = _upload(gcs, mav, mission_items(parse_mission(MISSION)))
    assert acks[0].type == mav.MAV_MISSION_INVALID and server.store.mission == []


def test_stalled_upload_is_re_requested_then_cancelled(mav):
    server = MissionServer()
    gcs = Gcs(server)
    gcs.exchange([mav.MAVLink_mission_count_message(1, 1, 2, 0)])
    requests, acks = 0, []
    for _ in range(30):  # 3 s of silence from the GCS
        replies = gcs.exchange([], dt=0.1)
        requests += len(_of(replies, "MISSION_REQUEST_INT"))
        acks += _of(replies, "MISSION_ACK")
    assert requests == 3
    assert acks and acks[0].type == mav.MAV_MISSION_OPERATION_CANCELLED


def test_clear_and_set_current(mav):
    server = MissionServer()
    gcs = Gcs(server)
    _upload(gcs, mav, mission_items(parse_mission(MISSION)))
    (cur,) = _of(gcs.exchange([mav.MAVLink_mission_set_current_message(1, 1, 2)]),
                 "MISSION_CURRENT")
    assert cur.seq == 2 and server.store.current == 2
    (ack,) = _of(gcs.exchange([mav.MAVLink_mission_clear_all_message(1, 1, 0)]), "MISSION_ACK")
    assert ack.type == 0 and server.store.mission == []
