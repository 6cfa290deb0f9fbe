"""Transports over real loopback sockets and a pty pair: intact delivery, corruption,
peers that disappear and come back, ports in use."""

from __future__ import annotations

import os
import socket
import time
import tty

import pytest

from companion.errors import EndpointInUseError
from companion.link.framing import Codec, FrameScanner
from companion.link.link import MavLink
from companion.link.transports import inproc_pair, open_transport, register_inproc


def _free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _detection(mav, i: int):
    return mav.MAVLink_veg_detection_message(
        1000 + i, i, i % 4, i, 0.5, 0.1, 0.2, 0.3, 0.4, 1.0 * i, -2.0, -0.5
    )


def _pump(receiver: MavLink, want: int, timeout_s: float = 3.0, senders=()) -> list:
    got: list = []
    t_end = time.monotonic() + timeout_s
    while len(got) < want and time.monotonic() < t_end:
        for s in senders:
            s.receive()  # lets servers accept and clients notice disconnects
        got += receiver.receive()
        time.sleep(0.002)
    return got


def _assert_detections(msgs, n):
    dets = [m for m in msgs if m.get_type() == "VEG_DETECTION"]
    assert [m.frame_number for m in dets] == list(range(n))
    assert all(m.time_usec == 1000 + m.frame_number for m in dets)


def test_udp_in_out_both_directions(mav):
    port = _free_port(socket.SOCK_DGRAM)
    server = MavLink(f"udpin:127.0.0.1:{port}")
    client = MavLink(f"udpout:127.0.0.1:{port}", Codec(255, 190))
    for i in range(50):
        client.send(_detection(mav, i))
    _assert_detections(_pump(server, 50), 50)
    # udpin answers the peer it heard from
    server.send(mav.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
    (hb,) = _pump(client, 1)
    assert hb.get_type() == "HEARTBEAT"
    server.close()
    client.close()


def test_udp_port_in_use_is_a_clear_error():
    port = _free_port(socket.SOCK_DGRAM)
    first = open_transport(f"udpin:127.0.0.1:{port}")
    try:
        with pytest.raises(EndpointInUseError, match=f"udpin:127.0.0.1:{port}.*already in use"):
            open_transport(f"udpin:127.0.0.1:{port}")
    finally:
        first.close()


def test_tcp_server_port_in_use_is_a_clear_error():
    port = _free_port()
    first = open_transport(f"tcpin:127.0.0.1:{port}")
    try:
        with pytest.raises(EndpointInUseError, match="already in use"):
            open_transport(f"tcpin:127.0.0.1:{port}")
    finally:
        first.close()


def test_tcp_messages_intact_and_corruption_dropped(mav):
    port = _free_port()
    server = MavLink(f"tcpin:127.0.0.1:{port}")
    client = MavLink(f"tcp:127.0.0.1:{port}", Codec(255, 190))
    _pump(server, 0, 0.05)
    codec = Codec(1, 1)
    frames = [codec.pack(_detection(mav, i)) for i in range(30)]
    corrupted = bytearray(frames[10])
    corrupted[15] ^= 0xFF
    frames[10] = bytes(corrupted)
    frames[20] = frames[20][:9]  # truncated
    for f in frames:
        client.transport.write(f)
    got = _pump(server, 28)
    assert [m.frame_number for m in got] == [i for i in range(30) if i not in (10, 20)]
    assert server.scanner.counters.rejected >= 2
    server.close()
    client.close()


def test_tcp_client_reconnects_when_server_returns(mav):
    port = _free_port()
    server = MavLink(f"tcpin:127.0.0.1:{port}")
    client = MavLink(f"tcp:127.0.0.1:{port}", Codec(255, 190))
    client.send(_detection(mav, 0))
    assert len(_pump(server, 1)) == 1
    server.close()  # the peer disappears...
    deadline = time.monotonic() + 3
    while client.transport.connected and time.monotonic() < deadline:
        client.receive()
        time.sleep(0.01)
    assert not client.transport.connected
    server = MavLink(f"tcpin:127.0.0.1:{port}")  # ...and returns on the same port
    got = []
    deadline = time.monotonic() + 5
    i = 1
    while not got and time.monotonic() < deadline:
        client.send(_detection(mav, i))
        i += 1
        got = _pump(server, 1, 0.2)
    assert got, "client did not reconnect"
    assert client.transport.reconnects == 1
    server.close()
    client.close()


def test_tcp_server_accepts_a_client_that_comes_back(mav):
    port = _free_port()
    server = MavLink(f"tcpin:127.0.0.1:{port}")
    for round_ in range(2):
        client = MavLink(f"tcp:127.0.0.1:{port}", Codec(255, 190))
        client.send(_detection(mav, round_))
        (msg,) = _pump(server, 1)
        assert msg.frame_number == round_
        client.close()
    assert server.transport.reconnects == 1
    server.close()


def test_serial_over_pty_pair(mav):
    master, slave = os.openpty()
    tty.setraw(master)
    link = MavLink(f"{os.ttyname(slave)},500000")
    codec = Codec(1, 1)
    frames = [codec.pack(_detection(mav, i)) for i in range(40)]
    bad = bytearray(frames[5])
    bad[1] = 200  # corrupted length
    frames[5] = bytes(bad)
    os.write(master, b"\x00\xfd\x01garbage" + b"".join(frames))
    got = _pump(link, 39)
    assert [m.frame_number for m in got] == [i for i in range(40) if i != 5]
    # and back towards the master side
    link.send(mav.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
    time.sleep(0.05)
    (hb,) = FrameScanner().feed(os.read(master, 4096))
    assert hb.get_type() == "HEARTBEAT"
    link.close()
    os.close(master)
    os.close(slave)


def test_serial_device_that_disappears_and_returns(mav, tmp_path):
    """A USB serial adapter unplugged and replugged: the link reopens the same path."""
    path = tmp_path / "ttyVEG"
    master, slave = os.openpty()
    tty.setraw(master)
    os.symlink(os.ttyname(slave), path)
    link = MavLink(f"{path},500000")
    os.write(master, Codec(1, 1).pack(_detection(mav, 0)))
    assert len(_pump(link, 1)) == 1
    # unplug: the device node vanishes and the open port stops working
    os.close(master)
    os.close(slave)
    path.unlink()
    deadline = time.monotonic() + 2
    while link.transport.connected and time.monotonic() < deadline:
        link.receive()
        link.send(_detection(mav, 99))
        time.sleep(0.01)
    assert not link.transport.connected
    # replug
    master, slave = os.openpty()
    tty.setraw(master)
    os.symlink(os.ttyname(slave), path)
    got = []
    deadline = time.monotonic() + 3
    while not got and time.monotonic() < deadline:
        os.write(master, Codec(1, 1).pack(_detection(mav, 1)))
        got = _pump(link, 1, 0.2)
    assert got and got[0].frame_number == 1
    assert link.transport.reconnects == 1
    link.close()
    os.close(master)
    os.close(slave)


def test_inproc_pair_and_registry(mav):
    a, b = inproc_pair()
    la, lb = MavLink(a), MavLink(b)
    la.send(_detection(mav, 0))
    (msg,) = lb.receive()
    assert msg.frame_number == 0
    mine = MavLink(register_inproc("fc-test"))
    theirs = MavLink("inproc:fc-test")
    theirs.send(_detection(mav, 3))
    (msg,) = mine.receive()
    assert msg.frame_number == 3
