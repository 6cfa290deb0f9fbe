"""Router: MAVLink routing rules over in-process links, counters, tlogs, floods."""

from __future__ import annotations

import os

import pytest

from companion.errors import VegError
from companion.link.framing import Codec
from companion.link.link import MavLink
from companion.link.router import Router
from companion.link.transports import inproc_pair


class Peer:
    """The far end of a router link, with its own MAVLink ids."""

    def __init__(self, router: Router, name: str, sysid: int, compid: int, tlog=None):
        a, b = inproc_pair(name)
        router.add_link(name, MavLink(a), tlog)
        self.link = MavLink(b, Codec(sysid, compid))

    def send(self, msg):
        self.link.send(msg)

    def got(self):
        return self.link.receive()


def _hb(mav):
    return mav.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)


def _setup(mav, tmp_path=None):
    r = Router([(1, 191)])
    fc = Peer(r, "fc", 1, 1, tmp_path / "fc.tlog" if tmp_path else None)
    gcs = Peer(r, "gcs", 255, 190)
    api = Peer(r, "api", 245, 190)
    for p in (fc, gcs, api):
        p.send(_hb(mav))
    local = r.tick()
    return r, fc, gcs, api, local


def test_broadcast_goes_everywhere_but_back(mav):
    _r, fc, gcs, api, local = _setup(mav)
    assert len(local) == 3  # heartbeats reach the local components
    assert [m.get_type() for m in gcs.got()] == ["HEARTBEAT", "HEARTBEAT"]  # fc's and api's
    assert len(fc.got()) == 2 and len(api.got()) == 2


def test_targeted_messages_go_only_where_the_target_lives(mav):
    r, fc, gcs, api, _ = _setup(mav)
    for p in (fc, gcs, api):
        p.got()
    gcs.send(mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    local = r.tick()
    assert [m.get_type() for m in fc.got()] == ["COMMAND_LONG"]
    assert api.got() == []  # not for the API client
    assert local == []  # for the FC (1, 1), not for our component (1, 191)
    # an answer goes back to the GCS only
    fc.send(mav.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190))
    r.tick()
    assert [m.get_type() for m in gcs.got()] == ["COMMAND_ACK"]
    assert api.got() == []


def test_unknown_target_is_dropped_and_counted(mav):
    r, fc, gcs, api, _ = _setup(mav)
    for p in (fc, gcs, api):
        p.got()
    gcs.send(mav.MAVLink_command_long_message(42, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    r.tick()
    assert fc.got() == [] and api.got() == []
    assert r.stats()["gcs"]["no_route"] == 1


def test_frames_are_forwarded_unchanged_and_logged(mav, tmp_path):
    r, fc, gcs, _api, _ = _setup(mav, tmp_path)
    gcs.got()
    codec = Codec(1, 1)
    frame = codec.pack(mav.MAVLink_attitude_message(5, 0.1, 0.2, 0.3, 0, 0, 0))
    fc.link.transport.write(frame)
    r.tick()
    (att,) = [m for m in gcs.got() if m.get_type() == "ATTITUDE"]
    assert bytes(att.get_msgbuf()) == frame
    r.close()
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tmp_path / "fc.tlog"))
    kinds = []
    while (m := log.recv_match()) is not None:
        kinds.append(m.get_type())
    assert "ATTITUDE" in kinds and "HEARTBEAT" in kinds  # pymavlink reads our tlog


def test_a_flooding_gcs_cannot_starve_the_fc_link(mav):
    r, fc, gcs, api, _ = _setup(mav)
    for p in (fc, gcs, api):
        p.got()
    for i in range(1000):
        gcs.send(mav.MAVLink_param_request_read_message(1, 1, b"X", i))
    fc.send(mav.MAVLink_attitude_message(7, 0, 0, 0, 0, 0, 0))
    r.tick()
    assert any(m.get_type() == "ATTITUDE" for m in gcs.got())  # routed in the same tick
    assert r.stats()["gcs"]["deferred"] > 0
    for _ in range(10):
        r.tick()
    assert sum(1 for m in fc.got() if m.get_type() == "PARAM_REQUEST_READ") == 1000


def test_corrupted_bytes_on_a_link_never_stop_routing(mav):
    r, fc, gcs, _api, _ = _setup(mav)
    gcs.got()
    fc.link.transport.write(os.urandom(5000))
    fc.send(mav.MAVLink_attitude_message(9, 0, 0, 0, 0, 0, 0))
    r.tick()
    assert any(m.get_type() == "ATTITUDE" for m in gcs.got())
    assert r.stats()["fc"]["dropped_bytes"] > 0


def test_a_static_route_delivers_before_the_target_has_spoken(mav):
    r = Router([])
    fc = Peer(r, "fc", 1, 1)
    comp = Peer(r, "companion", 1, 191)
    comp.send(mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    r.tick()
    assert fc.got() == [] and r.stats()["companion"]["no_route"] == 1  # nobody knows (1, 1)
    r.add_route((1, 1), "fc")  # as the demo's router does for the FC
    comp.send(mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    r.tick()
    assert [m.get_type() for m in fc.got()] == ["COMMAND_LONG"]
    with pytest.raises(VegError, match="no link named 'gcs'"):
        r.add_route((255, 190), "gcs")
